"""Which inputs carry a learned navigator's rounding sensitivity, and at what size of the target estimate.

:mod:`geomagnav.experiments.sensitivity` measures how far a navigator's actions move when every reading moves
by a relative 1e-7. This splits that change by input group: the policy is fed the inputs of the recorded
flight with one group taken from the perturbed replay and the rest from the clean one, so each group's share
is the change that passes through it alone. It also buckets the change of the first fit's log σ_major (the
error ellipse's major axis, :mod:`geomagnav.inputs.estimator`) by the size of σ_major, and by the distance of
the fit's target estimate.

The groups follow the layout of ``strapdown-world`` (45 inputs) and ``strapdown-kalman`` (54, the Kalman
filter's aim last; :mod:`geomagnav.inputs.kinds`).

``python -m analysis.sensitivity_attribution --agent ppo --model ppo-strapdown [--noise none]``
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import numpy as np

from geomagnav.agents.learned import LearnedNavigator
from geomagnav.agents.registry import make_navigator
from geomagnav.experiments.flatness import kind_inputs
from geomagnav.experiments.sensitivity import CHANGED, Flight, default_flight, perturbed

GROUPS: dict[str, range] = {
    "last reading and action (0-7)": range(0, 8), "short fit (8-17)": range(8, 18),
    "long fit (18-27)": range(18, 28), "short fit's target, bearing and distance (29-31)": range(29, 32),
    "short fit's ellipse (32-35)": range(32, 36), "long fit's target, bearing and distance (36-38)": range(36, 39),
    "long fit's ellipse (39-42)": range(39, 43), "heading (43-44)": range(43, 45),
}
KALMAN_GROUPS: dict[str, range] = {"Kalman aim (45-47)": range(45, 48), "Kalman target (48-50)": range(48, 51),
                                   "Kalman ellipse (51-52)": range(51, 53)}
SIGMA_MAJOR, TARGET_DISTANCE = 32, 31  # the short fit's log(1 + σ_major), log(1 + ‖Δp_u‖) in strapdown-world
BUCKETS_KM = ((0.0, 10.0), (10.0, 100.0), (100.0, 1000.0), (1000.0, np.inf))


@dataclass(frozen=True)
class Share:
    """The action change through one input group: its 90th percentile and the fraction of steps over
    :data:`~geomagnav.experiments.sensitivity.CHANGED`."""

    p90: float
    changed: float


def policy_actions(nav: LearnedNavigator, xs: np.ndarray, flight: Flight) -> np.ndarray:
    """The policy's actions (T, N, 2) fed the inputs ``xs`` (its memory reset where episodes start)."""
    state, actions = None, []
    for t in range(len(xs)):
        starts = flight.starts[t] if t else np.ones_like(flight.starts[t])
        action, state = nav.policy.predict(xs[t], state, starts, deterministic=True)
        actions.append(np.asarray(action, dtype=np.float64).reshape(-1, 2))
    return np.stack(actions)


def replayed_inputs(nav: LearnedNavigator, flight: Flight) -> tuple[np.ndarray, np.ndarray]:
    """The policy inputs (T, N, D) of ``nav`` on the flight's readings and on the same readings perturbed
    (:func:`~geomagnav.experiments.sensitivity.perturbed`)."""
    return kind_inputs(nav.kind, flight.obs, flight), kind_inputs(nav.kind, perturbed(flight.obs), flight)


def shares(nav: LearnedNavigator, flight: Flight, groups: dict[str, range],
           inputs: tuple[np.ndarray, np.ndarray]) -> dict[str, Share]:
    """The action change through each of ``groups`` alone, and through all inputs (``"all"``); ``inputs``:
    :func:`replayed_inputs`."""
    clean, moved = inputs
    base = policy_actions(nav, clean, flight)
    out = {}
    for name, cols in {**groups, "all": range(clean.shape[2])}.items():
        mixed = clean.copy()
        mixed[:, :, list(cols)] = moved[:, :, list(cols)]
        change = np.abs(policy_actions(nav, mixed, flight) - base).max(axis=2)[flight.flying]
        out[name] = Share(float(np.percentile(change, 90)), float((change > CHANGED).mean()))
    return out


def ellipse_by_size(flight: Flight, inputs: tuple[np.ndarray, np.ndarray]) -> list[tuple[str, float, int, float]]:
    """Rows (by what, bucket, steps, p90 of the change of log(1 + σ_major)): bucketed by σ_major and by the
    target estimate's distance (km); ``inputs``: :func:`replayed_inputs`."""
    clean, moved = inputs
    change = np.abs(moved[:, :, SIGMA_MAJOR] - clean[:, :, SIGMA_MAJOR])[flight.flying]
    rows = []
    for what, col in (("σ_major", SIGMA_MAJOR), ("target distance", TARGET_DISTANCE)):
        size = np.expm1(clean[:, :, col][flight.flying])
        for lo, hi in BUCKETS_KM:
            inside = (size >= lo) & (size < hi)
            if inside.any():
                rows.append((f"{what} {lo:g}-{hi:g} km", lo, int(inside.sum()),
                             float(np.percentile(change[inside], 90))))
    return rows


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agent", default="ppo", choices=("ppo", "ppo-lstm"))
    parser.add_argument("--model", default="ppo-strapdown", help="a strapdown model: shipped name or card path")
    parser.add_argument("--noise", default="none")
    args = parser.parse_args(argv)
    nav = make_navigator(args.agent, args.model, sensor="strapdown")
    if not isinstance(nav, LearnedNavigator) or nav.inputs not in ("strapdown-world", "strapdown-kalman"):
        parser.error("--model must be one strapdown-world or strapdown-kalman model (a pair's member), not a pair")
    flight = default_flight("strapdown", None, args.noise)
    groups = {**GROUPS, **(KALMAN_GROUPS if nav.inputs == "strapdown-kalman" else {})}
    print(f"{args.model}, noise {args.noise}: the action change through each input group alone")
    print("| inputs | p90 | steps > 1e-3 |\n|---|---|---|")
    inputs = replayed_inputs(nav, flight)
    for name, share in shares(nav, flight, groups, inputs).items():
        print(f"| {name} | {share.p90:.1e} | {100 * share.changed:.1f} % |")
    print("\n| short fit's log(1 + σ_major), by | steps | p90 of its change |\n|---|---|---|")
    for label, _, steps, p90 in ellipse_by_size(flight, inputs):
        print(f"| {label} | {steps} | {p90:.1e} |")


if __name__ == "__main__":
    main()
