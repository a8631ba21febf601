"""Research analyses (``python -m geomagnav.analysis.NAME``): nothing else in the package imports them."""
