"""geomagnav: map-free geomagnetic navigation on IGRF-14."""

__version__ = "0.1.0"
