"""A navigator and its ``+search`` twin on the same tasks: pairs per region, pooled over the regions."""

from __future__ import annotations

import pytest

from analysis.crust_search import Pair, alone_model, compare, places, pooled
from geomagnav.field import Region
from geomagnav.field.world import world_regions


def test_pooled_pairs_hold_every_regions_tasks_and_count_the_discordant_ones() -> None:
    a = Pair("Iberia", "wmmhr", "none", (True, True, False), (True, False, True), (0.9, 0.8, 0.0), (0.9, 0.0, 0.5))
    b = Pair("Borneo", "wmmhr", "none", (False,), (True,), (0.0,), (0.7,))
    both = pooled([a, b])[("wmmhr", "none")]
    assert both.alone == (True, True, False, False) and both.searching_spl == (0.9, 0.0, 0.5, 0.7)
    assert (both.only_alone, both.only_searching) == (1, 2)


def test_both_fly_the_same_tasks_of_a_held_out_region() -> None:
    pairs = compare("held-out", "ned", ["igrf14"], ["none", "5"], agent="mpsc", tasks=3, only=("Iberia",))
    assert [(p.region, p.field, p.noise) for p in pairs] == [("Iberia", "igrf14", "none"), ("Iberia", "igrf14", "5")]
    for p in pairs:
        assert len(p.alone) == len(p.searching) == len(p.searching_spl) == 3
        assert p.only_searching - p.only_alone == sum(p.searching) - sum(p.alone)


def test_a_default_that_searches_already_flies_its_card_alone() -> None:
    """Away from home the ned and strapdown defaults search, so the first of the two is their shipped card by
    name; at home, and for a default without a search (the heading reference's), it is the default."""
    amazon = dict(world_regions("held_out"))["Amazon"]
    assert alone_model("ppo-lstm", "ned", amazon) == "ppo-lstm-world"
    assert alone_model("ppo-lstm", "strapdown", amazon) == "ppo-lstm-strapdown"
    assert alone_model("ppo-lstm", "ned", Region()) is None
    assert alone_model("ppo-lstm", "heading-ref", amazon) is None and alone_model("mpsc", "ned", amazon) is None


def test_an_unknown_set_is_refused() -> None:
    with pytest.raises(ValueError, match="unknown set"):
        places("nowhere")
