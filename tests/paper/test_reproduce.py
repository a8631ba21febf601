"""`geomagnav reproduce`: a reduced run has every table and figure, and its numbers are its runs'."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from geomagnav.agents.loading import shipped_model
from geomagnav.cli import main
from geomagnav.envs import NavConfig
from geomagnav.envs.tasks import load_task_file, spanning_tasks
from geomagnav.experiments.recipe import Recipe, nav_from_record
from geomagnav.experiments.stats import mean_interval, t_interval, wilson_interval
from geomagnav.field import FieldGrid, GridSpec
from geomagnav.paper.reproduce import table3_tasks_file

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def reduced(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("reproduce")
    assert main(["reproduce", "--quick", "--tasks", "5", "--seeds", "2", "--decision-tasks", "2",
                 "--out", str(out), "--json", str(out / "copy.json")]) == 0
    return out


def test_report_has_every_table_and_figure(reduced: Path) -> None:
    text = (reduced / "REPORT.md").read_text()
    for heading in ("## Table 2", "## Table 3", "## Figure 5", "## Figure 6", "## Figure 7", "## Figure 10",
                    "## Figure 12"):
        assert heading in text, heading
    for name in ("fig5_field", "fig6_training", "fig7_city_pairs", "fig10_six_tasks", "fig12_decision_time"):
        assert f"(figures/{name}.png)" in text
        assert (reduced / "figures" / f"{name}.png").read_bytes()[:8] == PNG
    for label in ("`ppo-lstm`", "`ppo`", "`mpsc`", "`de`", "`mpsc-oracle`", "`filter-oracle`"):
        assert label in text
    assert "95.7 / 84.9" in text and "0.0625 / 0.1243 / 0.0657 / 0.2066" in text  # the paper's, side by side
    assert json.loads((reduced / "copy.json").read_text()) == json.loads((reduced / "report.json").read_text())


def test_table2_numbers_are_those_of_its_runs(reduced: Path) -> None:
    report = json.loads((reduced / "report.json").read_text())
    for label in ("ppo-lstm", "mpsc", "de"):
        for noise in ("none", "100"):
            episodes = [ep for seed in (0, 1) for ep in json.loads(
                (reduced / "table2" / f"evaluate-{label}-noise-{noise}-seed{seed}.json").read_text())["episodes"]]
            assert len(episodes) == 10
            row = report["table2"][label][noise]
            assert row["sr"]["value"] == pytest.approx(np.mean([ep["success"] for ep in episodes]))
            spl = [ep["success"] * ep["straight_km"] / max(ep["path_km"], ep["straight_km"]) for ep in episodes]
            assert row["spl"]["value"] == pytest.approx(np.mean(spl))
            assert row["sr"]["low"] <= row["sr"]["value"] <= row["sr"]["high"]


def test_table3_averages_its_six_tasks_and_seeds(reduced: Path) -> None:
    t3 = json.loads((reduced / "report.json").read_text())["table3"]
    assert len(t3["tasks"]) == 6 and t3["seeds"] == 2
    for label in ("ppo-lstm", "ppo", "mpsc", "de"):
        per_task = t3["per_task"][label]
        # every task has the same number of seeds, so the mean over episodes is the mean of the task means
        assert t3["average"][label]["heading_mae"]["value"] == pytest.approx(
            np.mean([r["heading_mae"] for r in per_task]))


def test_wilson_and_t_intervals_match_hand_values() -> None:
    iv = wilson_interval(5, 10)  # p = 0.5: centre 0.5, half 1.96·√(0.025 + 0.0096)/1.384
    assert (iv.low, iv.high) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(0, 10).high == pytest.approx(0.2775, abs=1e-4) and wilson_interval(0, 10).low == 0.0
    iv = t_interval([1.0, 2.0, 3.0])  # s = 1, t(0.975, 2) = 4.3027
    assert (iv.low, iv.high) == pytest.approx((2 - 4.3027 / math.sqrt(3), 2 + 4.3027 / math.sqrt(3)), abs=1e-4)
    assert math.isnan(t_interval([0.4]).low)
    iv = mean_interval([0.0, 1.0, 1.0, 1.0], bounds=(0.0, 1.0))  # 0.75 ± 1.96·0.5/2, clipped at 1
    assert (iv.low, iv.high) == pytest.approx((0.75 - 0.49, 1.0), abs=1e-4)


def test_table3_task_file_is_the_spanning_construction(grid: FieldGrid) -> None:
    shipped = load_task_file(table3_tasks_file(), grid.region)
    assert shipped == spanning_tasks(grid.region)
    starts = np.column_stack(grid.region.to_plane(*np.array([t.start for t in shipped]).T))
    targets = np.column_stack(grid.region.to_plane(*np.array([t.target for t in shipped]).T))
    d = targets - starts
    np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 300.0, atol=1e-3)
    bearings = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 360
    np.testing.assert_allclose(bearings, [0, 60, 120, 180, 240, 300], atol=1e-3)
    lats = np.array([t.start[0] + t.target[0] for t in shipped]) / 2
    assert (lats[:3] > -10).all() and (lats[3:] < -10).all()  # three tasks in each half of the region


@pytest.mark.parametrize("name", ["ppo-lstm-dagger-noise", "ppo-lstm-noisefree", "ppo"])
def test_every_shipped_model_can_be_retrained_from_its_card(name: str) -> None:
    """The Table 2 models: ``ppo``, ``ppo-lstm-noisefree`` and the default pair's members."""
    path = shipped_model(name)
    assert path is not None
    card = json.loads(path.read_text())
    recipe = Recipe.from_card(card)
    assert json.loads(json.dumps(recipe.nav.as_dict())) == card["env"]
    trained = card["trained"]["timesteps"]
    assert recipe.timesteps is not None and 0.99 * trained <= recipe.timesteps <= trained
    plain = json.loads(json.dumps(NavConfig().as_dict()))
    assert nav_from_record(plain) == NavConfig()
    assert nav_from_record({**plain, "sensor": "strapdown"}) == NavConfig(sensor="strapdown")
    # a card trained on WMMHR retrains on it
    wmmhr = json.loads(json.dumps(NavConfig(grid=GridSpec(field="wmmhr")).as_dict()))
    assert wmmhr["grid"]["field"] == "wmmhr" and nav_from_record(wmmhr) == NavConfig(grid=GridSpec(field="wmmhr"))
    with pytest.raises(ValueError, match="cannot retrain"):
        nav_from_record({**plain, "r_goal": 123.0})


def test_bad_counts_give_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["reproduce", "--quick", "--seeds", "0", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("geomagnav reproduce: error:") and err.count("\n") == 1


def test_full_mode_retrains_a_card_recipe_and_picks_it_up_again(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """The default is a noise-gated pair: full mode retrains both members (on a tiny budget here), writes
    a pair of them, shares the quiet member with the ``ppo-lstm-noisefree`` reference, and keeps
    finished models when run again."""
    from geomagnav.agents.gated import NoiseGatedNavigator
    from geomagnav.agents.loading import load_learned_navigator
    from geomagnav.paper import reproduce

    # the recipe, on a tiny budget
    monkeypatch.setattr(reproduce, "card_recipe", lambda card: replace(Recipe.from_card(card), timesteps=2048))
    pair_path = reproduce.retrain(reproduce.Entry("ppo-lstm", "ppo-lstm"), tmp_path, progress=False)
    pair = json.loads(pair_path.read_text())
    shipped_pair = json.loads(shipped_model("ppo-lstm").read_text())  # type: ignore[union-attr]
    assert pair["gate"] == shipped_pair["gate"] and "evaluation" not in pair

    for role, file in shipped_pair["members"].items():
        card_path = (pair_path.parent / pair["members"][role]).resolve()
        assert card_path == (tmp_path / "train" / Path(file).stem / "ppo-lstm.json").resolve()
        card, shipped = json.loads(card_path.read_text()), json.loads(shipped_model(Path(file).stem).read_text())
        # every setting of the shipped card is retrained as it was; keys it lacks (added since) take their
        # defaults (its lstm_kernel, nn.LSTM's where the card was trained before the key, is stated by its migration)
        settings, stated = card["recipe"]["hyperparameters"], shipped["recipe"]["hyperparameters"]
        assert settings == settings | stated
        assert set(settings) - set(stated) <= {"learning_rate_final", "actor_warmup_updates", "checkpoint_every_s"}
        assert card["env"] == shipped["env"] and card["inputs"] == shipped["inputs"]
        assert card["recipe"]["seed"] == shipped["recipe"]["seed"] and card["trained"]["timesteps"] >= 2048
    assert isinstance(load_learned_navigator("ppo-lstm", pair_path), NoiseGatedNavigator)
    quiet = (pair_path.parent / pair["members"]["quiet"]).resolve()
    mtime = quiet.stat().st_mtime_ns
    assert reproduce.retrain(reproduce.Entry("ppo-lstm", "ppo-lstm"), tmp_path, progress=False) == pair_path
    assert reproduce.retrain(reproduce.Entry("ppo-lstm-noisefree", "ppo-lstm", "ppo-lstm-noisefree"), tmp_path,
                             progress=False).resolve() == quiet
    assert quiet.stat().st_mtime_ns == mtime  # an interrupted reproduce keeps finished models


def test_a_card_trained_in_another_region_is_retrained_in_it() -> None:
    """`geomagnav train --region --crs --date` records the grid in the card's env; the recipe rebuilds it."""
    from datetime import date

    from geomagnav.field import GridSpec, Region

    nav = NavConfig().replace(noise="100", grid=GridSpec(region=Region(-35.0, -30.0, 145.0, 152.0),
                                                         when=date(2020, 6, 1)))
    env = json.loads(json.dumps(nav.as_dict()))
    assert nav_from_record(env) == nav and nav_from_record(env).grid.region.crs == "EPSG:32755"


def test_a_world_cards_env_is_rebuilt_from_its_recipe() -> None:
    from geomagnav.envs import NavConfig
    from geomagnav.experiments.recipe import env_options, world_config

    nav = world_config(NavConfig(sensor="strapdown").replace(noise=100, noise_scales=(0.0, 1.0)))
    assert nav_from_record(json.loads(json.dumps(nav.as_dict()))) == nav and len(nav.regions) == 31
    assert env_options(nav).endswith(" --world") and "--sensor strapdown" in env_options(nav)
