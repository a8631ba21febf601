"""The shipped learned models load without pickle and navigate the real field."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from geomagnav.agents.loading import shipped_model
from geomagnav.agents.registry import make_navigator
from geomagnav.agents.search import StuckSearch
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import place_task, random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid


@pytest.mark.parametrize(("agent", "model"), [("ppo-lstm", "ppo-lstm-noisefree"), ("ppo", None)])
def test_noise_free_models_reach_lobito_from_luanda(grid: FieldGrid, agent: str, model: str | None) -> None:
    task = place_task(grid.region, "Luanda", "Lobito")
    ep = run_tasks(make_navigator(agent, model), [task], NavConfig(), grid, seed=0, progress=False).episodes[0]
    assert ep.success and ep.final_error_km < 10.0


@pytest.mark.parametrize(("model", "floor"), [(None, 0.7), ("ppo-lstm-dagger-noise", 0.7)])
def test_noise_trained_models_navigate_under_noise(grid: FieldGrid, model: str | None, floor: float) -> None:
    """Their cards say 88 % (the default pair) and 90 % (its noisy member) SR at 100 nT on the Table 2
    tasks; on another task set (60 tasks: ±6 points of sampling error) they stay above a floor well under
    that."""
    tasks = random_tasks(grid, 60, seed=77)
    run = run_tasks(make_navigator("ppo-lstm", model), tasks, NavConfig().replace(noise=100), grid, seed=1,
                    progress=False)
    assert run.metrics()["sr"] >= floor


def test_the_default_card_states_what_its_command_measures(grid: FieldGrid) -> None:
    """The card's Table 2 numbers are those of ``geomagnav evaluate`` now. The margin, 6 episodes in 300:
    rounding on another CPU or library release changes the flights of the episodes decided at the margin and
    can turn their outcome (2 of 300 seen); a change of the navigator moves far more."""
    from geomagnav.experiments.evaluate import measure_model

    path = shipped_model("ppo-lstm")
    card = json.loads(path.read_text())
    for noise, m in measure_model("ppo-lstm", path, 300, 0, grid).items():
        for key in ("sr", "spl", "false_success_rate"):
            assert abs(m[key] - card["evaluation"][noise][key]) <= 6 / 300, (noise, key)


SHIPPED = ("ppo-lstm", "ppo-lstm-noisefree", "ppo-lstm-dagger-noise", "ppo", "ppo-lstm-strapdown", "ppo-lstm-world",
           "ppo-lstm-strapdown-noise", "ppo-lstm-strapdown-dagger",
           "ppo-lstm-strapdown-kalman", "ppo-lstm-world-dagger", "ppo-lstm-world-noise", "ppo-lstm-world-noisefree",
           "ppo-world", "ppo-strapdown", "ppo-lstm-heading-ref", "ppo-lstm-heading-ref-noise",
           "ppo-lstm-heading-ref-world", "ppo-lstm-heading-ref-world-noise", "ppo-lstm-heading-ref-world-noisefree",
           "ppo-heading-ref-world")


def test_only_the_models_a_command_loads_are_shipped() -> None:
    """``ppo``, the default ``ppo-lstm`` pair and its two members, the two world navigators (noise-gated pairs
    too) and their members, the heading reference's two pairs (home and world) and their own members, the DAgger
    students they were fine-tuned from (their ``--init``), and the three memoryless world students of ``--agent
    ppo`` (NED, strapdown, heading reference); retired models are rebuilt from the training commands in
    CHANGELOG.md (Retired models), not shipped."""
    folder = shipped_model("ppo")
    assert folder is not None
    assert sorted(p.stem for p in folder.parent.glob("*.json")) == sorted(SHIPPED)
    weights = sorted(p.name for p in folder.parent.glob("*.safetensors"))
    pairs = ("ppo-lstm", "ppo-lstm-strapdown", "ppo-lstm-world", "ppo-lstm-heading-ref",  # their members' weights
             "ppo-lstm-heading-ref-world")
    assert weights == sorted(f"{name}.safetensors" for name in SHIPPED if name not in pairs)


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_cards_carry_their_measurements(name: str) -> None:
    path = shipped_model(name)
    assert path is not None
    card = json.loads(path.read_text())
    assert card["format"] == "geomagnav-model"
    if "members" in card:  # a noise-gated pair of shipped models, made by the ship command
        assert card["command"].startswith("python -m geomagnav.paper.ship --pair")
        assert all(path.with_name(file).is_file() for file in card["members"].values())
    else:
        assert path.with_name(card["weights"]).stat().st_size < 1_000_000
        assert card["trained"]["command"].startswith("geomagnav train")
    assert path.stat().st_size < 10_000  # a card holds what loading and reporting need, each once
    for half in ("none", "100"):
        assert 0.0 <= card["evaluation"][half]["sr"] <= 1.0
        assert card["evaluation"][half]["command"].startswith("geomagnav evaluate")


def test_the_strapdown_default_is_the_world_navigator_and_navigates_far_from_its_training(grid: FieldGrid) -> None:
    """``--agent ppo-lstm --sensor strapdown`` is the world navigator with its search away from the paper's
    region; in a held-out region (Japan, never trained on) it reaches most targets noise-free (per region:
    docs/report/WORLD.md)."""
    from geomagnav.field import GridSpec
    from geomagnav.field.world import world_regions

    region = dict(world_regions("held_out"))["Japan"]
    searching = make_navigator("ppo-lstm", sensor="strapdown", region=region)
    assert isinstance(searching, StuckSearch) and searching.name == "ppo-lstm+search"
    navigator = searching.inner
    assert navigator.inputs == "strapdown-world" and navigator.sensor == "strapdown"
    assert _is_model(navigator.quiet, "ppo-lstm-strapdown-kalman") and navigator.quiet.inputs == "strapdown-kalman"
    japan = FieldGrid.load(GridSpec(region=region))
    tasks = random_tasks(japan, 30, seed=5)
    run = run_tasks(searching, tasks, NavConfig(grid=japan.spec, sensor="strapdown"), japan, seed=5, progress=False)
    assert run.metrics()["sr"] >= 0.8


def _is_model(member: Any, name: str) -> bool:
    """Whether the learned navigator ``member`` flies the weights of shipped model ``name``."""
    from geomagnav.agents.loading import load_learned_navigator

    return np.array_equal(member.policy.w_ih, load_learned_navigator("ppo-lstm", name).policy.w_ih)


def test_the_strapdown_default_is_one_model_everywhere() -> None:
    """``--agent ppo-lstm --sensor strapdown`` is ``ppo-lstm-strapdown`` in the paper's region too: the
    student of ``kalman`` on a clean sensor, the noisy member on a noisy one, chosen by the vehicle's own
    gate (agents.gated), not by the region."""
    from geomagnav.field import Region

    for navigator in (make_navigator("ppo-lstm", sensor="strapdown"),
                      make_navigator("ppo-lstm", sensor="strapdown", region=Region())):
        assert _is_model(navigator.quiet, "ppo-lstm-strapdown-kalman")
        assert _is_model(navigator.noisy, "ppo-lstm-strapdown-noise") and navigator.lead == "noisy"


def test_the_heading_reference_default_is_its_own_pair_at_home_and_in_the_world() -> None:
    """``--sensor heading-ref`` flies its own pair in the paper's region (the ned pair's clean member, a noisy
    member that reads the observed heading) and elsewhere (a world student that reads it, and a clean member taught
    on the starts it gives); the hull's reading from 0.2° at home and from 0.06° away."""
    from geomagnav.agents.referenced import HULL_ALWAYS_DEG, HULL_ALWAYS_WORLD_DEG, ReferencedChoice
    from geomagnav.field import Region
    from geomagnav.field.world import world_regions

    home = make_navigator("ppo-lstm", sensor="heading-ref", region=Region())
    assert isinstance(home, ReferencedChoice) and home.hull_always_deg == HULL_ALWAYS_DEG
    assert _is_model(home.ned.quiet, "ppo-lstm-noisefree") and _is_model(home.ned.noisy, "ppo-lstm-heading-ref-noise")
    assert home.ned.sensor == "heading-ref" and home.ned.noisy.inputs == "estimator-uncertainty-heading"
    card = json.loads(shipped_model("ppo-lstm-heading-ref").read_text())
    assert card["env"]["sensor"] == "heading-ref"  # the env of the member whose sensor the pair reads
    away = make_navigator("ppo-lstm", sensor="heading-ref", region=dict(world_regions("held_out"))["Amazon"])
    assert isinstance(away, ReferencedChoice) and away.hull_always_deg == HULL_ALWAYS_WORLD_DEG
    assert HULL_ALWAYS_WORLD_DEG < HULL_ALWAYS_DEG
    assert _is_model(away.ned.quiet, "ppo-lstm-heading-ref-world-noisefree") and away.ned.quiet.inputs == "ned-world"
    assert _is_model(away.ned.noisy, "ppo-lstm-heading-ref-world-noise")
    assert away.ned.noisy.inputs == "ned-world-heading"
    assert away.ned.sensor == "heading-ref" and away.ned.threshold_nT == 30.0 and away.ned.lead == "noisy"
    memoryless = make_navigator("ppo", sensor="heading-ref", region=dict(world_regions("held_out"))["Amazon"])
    assert isinstance(memoryless, ReferencedChoice) and memoryless.ned.inputs == "ned-world-heading"


def test_the_ned_default_is_the_paper_pair_at_home_and_the_world_navigator_elsewhere() -> None:
    from geomagnav.agents.gated import NoiseGatedNavigator
    from geomagnav.field import Region
    from geomagnav.field.world import world_regions

    assert isinstance(make_navigator("ppo-lstm", sensor="ned", region=Region()), NoiseGatedNavigator)
    assert isinstance(make_navigator("ppo-lstm"), NoiseGatedNavigator)  # no region given: the paper's
    away = make_navigator("ppo-lstm", sensor="ned", region=dict(world_regions("held_out"))["Amazon"])
    assert isinstance(away, StuckSearch) and away.inner.inputs == "ned-world"
    # no sensor given: the env's default, ned, and still the region's model (not the paper pair abroad)
    assert make_navigator("ppo-lstm", region=dict(world_regions("held_out"))["Amazon"]).inner.inputs == "ned-world"
    assert isinstance(make_navigator("ppo-lstm", region=Region()), NoiseGatedNavigator)


def test_away_from_home_the_ned_and_strapdown_defaults_search_once_and_a_named_model_flies_as_it_is() -> None:
    """The defaults of :data:`~geomagnav.agents.loading.SEARCHING_DEFAULTS` come wrapped in their search away
    from the paper's region: ``+search`` adds no second one, ``+hard-iron`` goes inside it (the search watches
    the calibrated reading), ``--model NAME`` flies the card without it, and the heading reference's default
    and the memoryless ``ppo`` go without."""
    from geomagnav.agents.calibrated import HardIronCalibrated
    from geomagnav.agents.gated import NoiseGatedNavigator
    from geomagnav.agents.loading import searches_by_default
    from geomagnav.agents.referenced import ReferencedChoice
    from geomagnav.field import Region
    from geomagnav.field.world import world_regions

    amazon = dict(world_regions("held_out"))["Amazon"]
    for sensor in ("ned", "strapdown"):
        assert searches_by_default("ppo-lstm", sensor, amazon) and not searches_by_default("ppo-lstm", sensor, None)
        again = make_navigator("ppo-lstm+search", sensor=sensor, region=amazon)
        assert isinstance(again, StuckSearch) and isinstance(again.inner, NoiseGatedNavigator)
        assert isinstance(make_navigator("ppo-lstm+search", sensor=sensor, region=Region()).inner,
                          NoiseGatedNavigator)
    named = make_navigator("ppo-lstm", "ppo-lstm-world", sensor="ned", region=amazon)
    assert isinstance(named, NoiseGatedNavigator) and named.inputs == "ned-world"
    calibrated = make_navigator("ppo-lstm+hard-iron", sensor="strapdown", region=amazon)
    assert isinstance(calibrated, StuckSearch) and isinstance(calibrated.inner, HardIronCalibrated)
    assert isinstance(calibrated.inner.inner, NoiseGatedNavigator)
    assert isinstance(make_navigator("ppo-lstm", sensor="heading-ref", region=amazon), ReferencedChoice)
    assert not isinstance(make_navigator("ppo", sensor="ned", region=amazon), StuckSearch)


def test_the_memoryless_world_students_are_the_default_of_ppo_away_from_home_and_under_strapdown() -> None:
    from geomagnav.field import Region
    from geomagnav.field.world import world_regions

    amazon = dict(world_regions("held_out"))["Amazon"]
    assert make_navigator("ppo", sensor="ned", region=Region()).inputs == "estimator-features"  # the paper's
    assert make_navigator("ppo", sensor="ned", region=amazon).inputs == "ned-world"
    strapdown = make_navigator("ppo", sensor="strapdown", region=amazon)
    assert strapdown.inputs == "strapdown-world" and strapdown.sensor == "strapdown"
