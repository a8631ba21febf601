"""What the map-free signature navigators (``mpsc``, ``de``) do with a heading reference's error.

The ``heading-ref`` reading is NED turned by the reference's error ε, which no map-free vehicle can
observe (its dead-reckoned track and its reading turn together). Near the target ε moves the reading
by H·ε across the target's horizontal field and leaves the along and vertical components, so with an
error these navigators work in the target's frame (:func:`geomagnav.envs.sensor.target_frame`) and
weigh the across component's normalized residual by

    1 / √(1 + (H_t σ_ε / (ζ D_across))²),

σ_ε the reference's stated 1σ (offset and drift together: the sensor's datasheet value, from the env's
config, never the error drawn), ζ D_across the success band in that component. Where H_t σ_ε is far
below the band the weight is 1 and the navigator is its NED self; where it is far above, it converges
on H and Z, as under ``strapdown``, and the across component only breaks the tie along their weak
direction. (Adding the fit's standard error to the band, so that a noisy sensor trusts the across
component more, lost 12–23 SR points of ``mpsc`` noise-free and gained 3 at 100 nT, 0.1°.)
"""

from __future__ import annotations

import math

import numpy as np

from geomagnav.envs.core import NavCore
from geomagnav.envs.sensor import get_sensor, target_frame
from geomagnav.envs.sensor.heading_reference import DRIFT_FRACTION


class ReferencedReading:
    """Mixin of a navigator that weighs the across component by the heading reference's stated error.

    ``heading_error_deg``: the reference's stated 1σ offset (degrees); None takes the bound env's.
    """

    heading_error_deg: float | None = None
    zeta: float = 0.008
    _heading_sigma: float = 0.0  # rad, offset and drift together; 0: the NED reading is used as it is

    def take_reference(self, core: NavCore, privileged: bool) -> None:
        """Take the reference's stated error and the success threshold from the core's config (what the
        vehicle's equipment and mission say): a privileged navigator reads the truth instead."""
        cfg = core.config
        self.zeta = cfg.zeta
        self._heading_sigma = 0.0
        if get_sensor(cfg.sensor).observes_heading and not privileged:
            offset = cfg.heading_error_deg if self.heading_error_deg is None else self.heading_error_deg
            self._heading_sigma = math.radians(offset) * math.hypot(1.0, DRIFT_FRACTION)

    def referenced_frame(self, observation: np.ndarray) -> np.ndarray:
        """Observations (N, 6 or 7) in the target's frame (N, 6) when the reference has an error, else unchanged
        (the caller's batch check then reads them as they came)."""
        return target_frame(observation) if self._heading_sigma > 0.0 else observation

    def weigh_across(self, obs: np.ndarray, inv_d: np.ndarray) -> np.ndarray:
        """1/D (k, 3) of target-frame observations (k, 6) with the across component weighed (module docstring)."""
        if self._heading_sigma == 0.0:
            return inv_d
        blur = obs[:, 3] * self._heading_sigma * inv_d[:, 1] / self.zeta
        out = inv_d.copy()
        out[:, 1] /= np.sqrt(1.0 + blur * blur)
        return out
