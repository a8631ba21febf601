"""What a map-free strapdown navigator lacks against its teacher: the gradient of H and Z.

``fit`` (:mod:`geomagnav.agents.classical.fit`) heads for its own field fit's target; ``fit-oracle`` is the
same navigator with the true gradient of H and Z in place of the fitted one, all else equal. The
difference between the two is what knowing the gradient is worth to a map-free navigator.

``python -m geomagnav.analysis.gradient_gap [--noises none,100]``: SR / SPL % of both on the selection
set (:mod:`geomagnav.paper.validation`), strapdown sensor.
"""

from __future__ import annotations

import argparse

from geomagnav.paper.validation import validate


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--noises", default="none,100", help="comma-separated noises (default none,100)")
    args = parser.parse_args(argv)
    for agent in ("fit", "fit-oracle"):
        for noise, m in validate(agent, None, "strapdown", args.noises.split(",")).items():
            print(f"{agent}, noise {noise}: SR {100 * m['sr']:.1f} % SPL {100 * m['spl']:.1f} % "
                  f"false {100 * m['false_success_rate']:.1f} % ({m['n_tasks']} tasks)")


if __name__ == "__main__":
    main()
