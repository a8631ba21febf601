"""The search with and without revisits on the same tasks (analysis.revisit_check)."""

from __future__ import annotations

import pytest

from analysis.crust_search import places
from analysis.revisit_check import compare, main
from geomagnav.field.world import world_regions


def test_where_the_search_never_escapes_revisits_change_nothing() -> None:
    """On the core field in the paper's region no vehicle is stuck, so none has a trap to come back to: the two
    fly the same tasks to the same ends."""
    (pair,) = compare("paper", "ned", ["igrf14"], ["none"], tasks=4)
    assert len(pair.alone) == 4 and pair.alone == pair.searching and pair.alone_spl == pair.searching_spl


def test_the_training_set_is_every_training_box_of_the_world() -> None:
    assert places("training") == world_regions("train") + world_regions("train_crust")


def test_a_radius_of_zero_is_refused_in_one_line(capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--revisit-km", "0"])
    assert stop.value.code == 2 and "--revisit-km must be > 0 km" in capsys.readouterr().err
