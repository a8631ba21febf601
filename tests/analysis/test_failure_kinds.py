"""How failed episodes end: each failure counted once, its signature distance read along its own track."""

from __future__ import annotations

import pytest

from analysis.failure_kinds import failures


def test_every_failure_has_one_ending_and_its_lowest_distance_on_its_track() -> None:
    flown, failed = failures("Yukon", agent="mpsc", tasks=6)
    assert flown == 6 and 1 <= len(failed) <= flown  # mpsc fails half of Yukon's tasks on the crust
    for f in failed:
        assert f.ended in ("left", "steps", "false")
        assert f.m_lowest <= min(f.m_start, f.m_end) and 0 <= f.lowest_at <= f.steps
        assert f.falling_at_exit == (f.ended == "left" and f.m_end <= f.m_lowest + 1.0)


def test_a_region_not_held_out_is_refused_with_the_names_there_are() -> None:
    with pytest.raises(ValueError, match="no held-out region 'Atlantis'; choose from Lapland"):
        failures("Atlantis")
