"""The search as it ships against a variant, on the same tasks (analysis.search_check)."""

from __future__ import annotations

import pytest

from analysis.crust_search import places
from analysis.search_check import compare, main, variant
from geomagnav.field.world import world_regions


@pytest.mark.parametrize("changes", [{"revisit_km": 30.0}, {"walk_ratio": 0.3}])
def test_where_the_search_never_escapes_a_variant_of_it_changes_nothing(changes: dict[str, float]) -> None:
    """On the core field in the paper's region no vehicle is stuck, so none has a trap to come back to or walk
    from: the two fly the same tasks to the same ends."""
    (pair,) = compare("paper", "ned", ["igrf14"], ["none"], changes, tasks=4)
    assert len(pair.alone) == 4 and pair.alone == pair.searching and pair.alone_spl == pair.searching_spl


def test_the_training_set_is_every_training_box_of_the_world() -> None:
    assert places("training") == world_regions("train") + world_regions("train_crust")


def test_a_variant_is_the_searchs_own_keywords() -> None:
    assert variant("revisit_km=30,walk_ratio=0.3") == {"revisit_km": 30.0, "walk_ratio": 0.3}


@pytest.mark.parametrize("text, message", [("revisit_km=-1", "revisit_km >= 0"), ("radius=3", "key=value"),
                                           ("walk_ratio=wide", "walk_ratio takes a number"),
                                           ("walk_ratio=1", "valley walks need")])
def test_a_variant_that_cannot_search_is_refused_in_one_line(text: str, message: str, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--with", text])
    assert stop.value.code == 2 and message in capsys.readouterr().err
