"""What a map-free navigator can locate the target with under each sensor: the field's gradients.

Under ``ned`` the reading carries X, Y and Z; under ``strapdown`` a navigator without a map knows the
horizontal intensity H and Z but not the declination D (its own is hidden in its unknown heading),
so only ∂(H, Z)/∂p constrains its position. This prints, over an evenly spaced lat/lon lattice of the
region, the angle between the H and Z gradients, the smallest singular value (nT/km) of the 2×2
∂(H, Z)/∂p against that of the 3×2 ∂(X, Y, Z)/∂p (how fast the best-observed combination changes
along the weakest direction), the region's declination range and the meridian convergence of its
plane. ``python -m analysis.strapdown_check [--lattice K]``.
"""

from __future__ import annotations

import argparse

import numpy as np
import pyproj

from geomagnav.field import FieldGrid


def gradient_conditioning(grid: FieldGrid, lattice: int) -> dict[str, np.ndarray]:
    """Per lattice point (K² of them, inset by half a cell): H–Z gradient angle (deg), smallest singular
    values (nT/km) of ∂(H, Z)/∂p and ∂(X, Y, Z)/∂p, and the declination (deg)."""
    region = grid.region
    cell_lat, cell_lon = (region.lat_max - region.lat_min) / lattice, (region.lon_max - region.lon_min) / lattice
    lat, lon = np.meshgrid(region.lat_min + cell_lat * (np.arange(lattice) + 0.5),
                           region.lon_min + cell_lon * (np.arange(lattice) + 0.5))
    n, e = region.to_plane(lat.ravel(), lon.ravel())
    b, g = grid.values(n, e), grid.gradients(n, e).reshape(-1, 3, 2)
    h = np.hypot(b[:, 0], b[:, 1])
    g_h = (b[:, :1] * g[:, 0] + b[:, 1:2] * g[:, 1]) / h[:, None]  # ∂H/∂p = (X ∂X + Y ∂Y) / H
    g_hz = np.stack([g_h, g[:, 2]], axis=1)
    cos = np.abs((g_h * g[:, 2]).sum(axis=1)) / (np.linalg.norm(g_h, axis=1) * np.linalg.norm(g[:, 2], axis=1))
    return {"angle_deg": np.degrees(np.arccos(np.minimum(cos, 1.0))),
            "weak_hz": np.linalg.svd(g_hz, compute_uv=False)[:, -1],
            "weak_xyz": np.linalg.svd(g, compute_uv=False)[:, -1],
            "declination_deg": np.degrees(np.arctan2(b[:, 1], b[:, 0])),
            "lat": lat.ravel(), "lon": lon.ravel()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lattice", type=int, default=10, help="K: a K×K lattice of points (default 10)")
    args = parser.parse_args()
    grid = FieldGrid.load()
    c = gradient_conditioning(grid, args.lattice)
    factors = pyproj.Proj(grid.region.crs).get_factors(c["lon"], c["lat"])
    convergence = np.abs(np.asarray(factors.meridian_convergence))
    print(f"{args.lattice}x{args.lattice} points of the region (min / median / max):")
    for label, key in (("angle between the H and Z gradients, deg", "angle_deg"),
                       ("weakest direction of d(H, Z)/dp, nT/km (strapdown, map-free)", "weak_hz"),
                       ("weakest direction of d(X, Y, Z)/dp, nT/km (ned)", "weak_xyz"),
                       ("declination, deg", "declination_deg")):
        v = c[key]
        print(f"  {label}: {v.min():.3g} / {np.median(v):.3g} / {v.max():.3g}")
    print(f"  |meridian convergence| of {grid.region.crs}, deg: max {convergence.max():.2f}")


if __name__ == "__main__":
    main()
