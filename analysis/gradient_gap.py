"""What a map-free strapdown navigator lacks against its teacher: the gradient of H and Z.

``fit`` (:mod:`geomagnav.agents.classical.fit`) heads for its own field fit's target; ``fit-oracle`` is the
same navigator with the true gradient of H and Z in place of the fitted one, all else equal. The
difference between the two is what knowing the gradient is worth to a map-free navigator; ``fit-oracle``
with the true gradient of H alone (Z's fitted) or of Z alone splits it by component.

``--curl`` asks instead whether the field's own law could supply part of it. A strapdown vehicle reads the
horizontal field as a vector in its own dead-reckoning frame (its body reading turned by its own heading),
and a field without currents is curl-free: along its track it measures how the horizontal field turns,
and ∂B_x/∂y = ∂B_y/∂x would turn that into the cross-track change of H, which its track barely samples. On
a sphere the law in local north/east components reads ∂Y/∂n − ∂X/∂e = Y tan(latitude) / R (the
meridians converge); the script prints, per region of the selection set, the median |∂Y/∂n − ∂X/∂e| of the
grid (plane axes, geographic components, as the simulator's sensor reads them), that metric term and what
is left after it, against the median |∇H|: the term needs the vehicle's latitude, which a map-free vehicle
does not have, and is of the size of the gradient itself away from the tropics.

``python -m analysis.gradient_gap [--noises none,100] [--curl]``: SR / SPL % on the selection set
(:mod:`geomagnav.paper.validation`), strapdown sensor.
"""

from __future__ import annotations

import argparse

import numpy as np

from geomagnav.agents.classical.fit import FitOracle
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.paper.validation import validate, validation_regions

EARTH_RADIUS_KM = 6371.2  # IGRF's reference radius
CURL_POINTS = 4000


def curl_table() -> list[str]:
    """Markdown rows: per selection region, medians of the curl, the metric term, their difference and ‖∇H‖ (nT/km)."""
    rows = ["| region | median abs(∂Y/∂n − ∂X/∂e) | median abs(Y tan(lat) / R) | median abs(their difference) "
            "| median ‖∇H‖ |",
            "|---|---|---|---|---|"]
    for name, region in validation_regions():
        grid = FieldGrid.load(GridSpec(region=region))
        rng = np.random.default_rng(0)
        n = rng.uniform(grid.n0 + 30, grid.n1 - 30, CURL_POINTS)
        e = rng.uniform(grid.e0 + 30, grid.e1 - 30, CURL_POINTS)
        s = grid.sample(n, e)
        s = s[np.isfinite(s).all(axis=1)]
        x, y, g, lat = s[:, 0], s[:, 1], s[:, 3:9].reshape(-1, 3, 2), np.radians(s[:, 9])
        curl = g[:, 1, 0] - g[:, 0, 1]
        metric = y * np.tan(lat) / EARTH_RADIUS_KM
        grad_h = np.linalg.norm((x[:, None] * g[:, 0] + y[:, None] * g[:, 1]) / np.hypot(x, y)[:, None], axis=1)
        rows.append(f"| {name} | {np.median(np.abs(curl)):.3f} | {np.median(np.abs(metric)):.3f} | "
                    f"{np.median(np.abs(curl - metric)):.3f} | {np.median(grad_h):.2f} |")
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noises", default="none,100", help="comma-separated noises (default none,100)")
    parser.add_argument("--curl", action="store_true", help="the field's curl against the gradient, per region")
    args = parser.parse_args(argv)
    if args.curl:
        print("\n".join(curl_table()))
        return
    agents = {"fit": "fit", "fit-oracle": "fit-oracle",
              "fit-oracle, true gradient of H only": lambda: FitOracle(true_rows=(0,)),
              "fit-oracle, true gradient of Z only": lambda: FitOracle(true_rows=(2,))}
    for label, agent in agents.items():
        for noise, m in validate(agent, None, "strapdown", args.noises.split(",")).items():
            print(f"{label}, noise {noise}: SR {100 * m['sr']:.1f} % SPL {100 * m['spl']:.1f} % "
                  f"false {100 * m['false_success_rate']:.1f} % ({m['n_tasks']} tasks)")


if __name__ == "__main__":
    main()
