"""How an input kind computes its inputs beyond its name: the options a model's card stores (``input_options``)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from geomagnav.inputs.estimator import RESIDUAL_FLOOR_NT, params


@dataclass(frozen=True, kw_only=True)
class InputOptions:
    """How a kind computes its inputs, beyond its name; a model's card stores the fields that differ from
    the defaults (``input_options``), and a card without them is flown with the defaults."""

    residual_floor_nT: float = RESIDUAL_FLOOR_NT
    """The residual (nT) the estimator's error-ellipse features add in quadrature to a fit's: on a clean
    sensor the residual is the field's curvature and rounding, and a floor above it keeps the ellipse from
    following a float32 unit of the readings (:mod:`.estimator`)."""

    reach_km: float = math.inf
    """How far (km) the length-like inputs reach, about: each of them — the fits' targets and error ellipses,
    the ``kalman`` filter's aim, target and ellipse — becomes r / (1 + r / reach) (:func:`.estimator.level`),
    bearings unchanged; inf: as computed. A target hundreds of km along a nearly degenerate gradient's
    unresolved axis moves by a relative ~2e-3 for a float32 unit of the readings; levelled, 10× less at 100 km.
    A student trained on levelled inputs grows as steep again, so no shipped model sets a reach
    (docs/reproducibility.md)."""

    @classmethod
    def from_card(cls, options: Mapping[str, Any] | None) -> InputOptions:
        """The options of a card's ``input_options`` (None: the defaults); ValueError naming an unknown key."""
        options = dict(options or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(options) - known)
        if unknown:
            raise ValueError(f"unknown input option(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        made = cls(**{k: float(v) for k, v in options.items()})
        made.params()  # refuses a floor or reach that is not a positive number
        return made

    def params(self) -> np.ndarray:
        """The estimator kernel's parameters for these options (:func:`.estimator.params`)."""
        return params(self.residual_floor_nT, self.reach_km)

    def to_card(self) -> dict[str, float]:
        """The fields that differ from the defaults (empty for a default kind)."""
        default = InputOptions()
        return {k: v for k, v in asdict(self).items() if v != getattr(default, k)}
