"""Where rounding reaches a recurrent student: every flown step counted once, a non-student refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from analysis.rounding_by_step import step_changes

MODELS = Path(__file__).resolve().parents[2] / "src" / "geomagnav" / "models"


def test_every_flown_step_has_one_change_at_its_step_of_the_episode() -> None:
    change, at = step_changes(MODELS / "ppo-lstm-strapdown-kalman.json", vehicles=4, steps=30)
    assert change.shape == at.shape == (4 * 30,)  # each vehicle's steps, whatever its episodes
    assert np.isfinite(change).all() and change.max() > 0
    assert at.min() == 0 and (at < 30).all()
    # a float32 unit of the readings moves this flat student's action by far less than a degree of heading
    assert np.percentile(change, 90) < 1e-2


def test_a_model_that_no_teacher_taught_is_refused() -> None:
    with pytest.raises(ValueError, match="not a recurrent DAgger student"):
        step_changes(MODELS / "ppo-lstm-world-noise.json", vehicles=2, steps=5)
