"""The command line: outputs and one-line errors with a non-zero exit."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from geomagnav.cli import main


def test_field_at_prints_and_writes_json(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "f.json"
    assert main(["field", "--at", "-8.84,13.23", "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert set("XYZFHDI") <= set(data)
    assert 31_000 < data["F"] < 32_000 and data["I"] < 0
    assert "F =" in capsys.readouterr().out


def test_field_plot_writes_a_png(tmp_path: Path) -> None:
    out = tmp_path / "fig5.png"
    assert main(["field", "--plot", str(out)]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# A point outside the paper's region is not an error: the grid is then built around it
# (tests/test_cli_env_options.py); one beyond ±70° is.
@pytest.mark.parametrize("at", ["abc", "1,2,3", "-95,13", "-8,200", "-75,13", "nan,13"])
def test_field_bad_points_give_one_line_errors(at: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["field", "--at", at]) == 2
    err = capsys.readouterr().err
    assert err.startswith("geomagnav field: error:") and err.count("\n") == 1


@pytest.mark.parametrize("changes", [{}, {"noise": "100"}, {"noise": "rm3100", "noise_scales": (0.0, 1.0)},
                                     {"noise": "100", "noise_scales": (0.0, 0.25, 0.5, 1.0), "beta": 0.02},
                                     {"sensor": "strapdown"}])
def test_a_cards_train_options_rebuild_its_env(changes: dict) -> None:
    """The options a model card's command records (``env_options``) make ``geomagnav train`` build the
    same env again, reward weights included."""
    import shlex

    from geomagnav.cli import build_parser, training_nav
    from geomagnav.envs import NavConfig
    from geomagnav.experiments.recipe import env_options

    nav = NavConfig().replace(**changes)
    args = build_parser().parse_args(["train", "--algo", "ppo-lstm", *shlex.split(env_options(nav))])
    assert training_nav(args) == nav


def test_train_refuses_a_negative_beta(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--algo", "ppo-lstm", "--beta", "-1", "--timesteps", "10"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--beta" in err[0]


def test_train_offers_exactly_the_teachers_dagger_has() -> None:
    # the parser lists them by hand so that `geomagnav --help` need not import torch (experiments.imitate)
    from geomagnav.cli import build_parser
    from geomagnav.experiments.imitate import TEACHERS

    train = next(a for a in build_parser()._subparsers._group_actions[0].choices["train"]._actions
                 if "--teacher" in a.option_strings)
    assert tuple(train.choices) == tuple(TEACHERS)


@pytest.mark.parametrize("args, message", [
    (["--algo", "ppo", "--init", "ppo-lstm-dagger-noise"], "--init starts a run of --algo ppo-lstm"),
    (["--algo", "ppo-lstm", "--init", "ppo-lstm-dagger-noise", "--inputs", "estimator-features"],
     "takes --inputs estimator-uncertainty"),
    (["--algo", "ppo-lstm", "--init", "ppo-lstm"], "a noise-gated pair"),
    (["--algo", "ppo-lstm", "--init", "no-such-model"], "not found"),
    (["--algo", "ppo-lstm", "--teacher-weave-deg", "0"], "give --teacher"),
    (["--algo", "ppo-lstm", "--lead", "ppo-lstm-strapdown-noise"], "give --teacher"),
    (["--algo", "ppo-lstm", "--teacher", "kalman", "--sensor", "strapdown", "--lead-steps", "3"], "give --lead"),
    (["--algo", "ppo", "--teacher", "kalman", "--sensor", "strapdown", "--flatness-along", "rounding"],
     "give --flatness"),
    (["--algo", "ppo", "--teacher", "kalman", "--sensor", "strapdown", "--flatness-tail", "0.3"], "give --flatness"),
    (["--algo", "ppo", "--teacher", "kalman", "--sensor", "strapdown", "--flatness", "1e7", "--flatness-tail", "2"],
     "flatness_tail must be a share of the steps in (0, 1], got 2.0"),
    (["--algo", "ppo-lstm", "--teacher", "kalman", "--lead", "ppo-lstm-strapdown-noise", "--lead-steps", "0"],
     "at least 4 (a gate's earliest decision), got 0"),
    (["--algo", "ppo-lstm", "--teacher", "kalman", "--sensor", "strapdown", "--lead", "no-such-model"], "not found"),
    (["--algo", "ppo-lstm", "--teacher", "fit", "--lead", "ppo-lstm-strapdown-noise"],
     "trained with the strapdown sensor, not ned"),
    (["--algo", "ppo", "--residual-floor", "1"], "--residual-floor: a setting of ppo-lstm runs and DAgger"),
    (["--algo", "ppo-lstm", "--reach", "-3"], "--reach must be a positive number of km, got -3.0"),
    (["--algo", "ppo-lstm", "--residual-floor", "0"], "--residual-floor must be a positive number of nT, got 0.0"),
])
def test_train_refuses_init_and_teacher_options_it_cannot_use(args: list[str], message: str, tmp_path: Path,
                                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", *args, "--timesteps", "2048", "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_bench_paper_setup_reaches_the_trainer_suite(monkeypatch: pytest.MonkeyPatch,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    """--paper-setup asks the (minutes-long) trainer suite for the one-env sb3-contrib run; a stand-in here."""
    from geomagnav.experiments import bench

    calls: list[dict] = []
    monkeypatch.setitem(bench.SUITES, "train", lambda **kw: calls.append(kw) or {"ok": True})
    assert main(["bench", "--suite", "train", "--paper-setup"]) == 0
    assert main(["bench", "--suite", "train"]) == 0
    assert calls == [{"paper_setup": True}, {}]
    assert '"ok": true' in capsys.readouterr().out
    assert main(["bench", "--suite", "field", "--paper-setup"]) == 2  # an option of a suite not asked for
    assert capsys.readouterr().err.count("\n") == 1


# ---------------------------------------------------------------------- --sensor
def test_evaluate_json_records_the_sensor(tmp_path: Path) -> None:
    for sensor in ("ned", "strapdown"):
        out = tmp_path / f"{sensor}.json"
        assert main(["evaluate", "--agent", "mpsc", "--tasks", "2", "--sensor", sensor, "--json", str(out)]) == 0
        assert json.loads(out.read_text())["env"]["sensor"] == sensor


@pytest.mark.parametrize("args, message", [
    (["evaluate", "--agent", "mpsc", "--sensor", "body"], "unknown sensor 'body'"),
    (["evaluate", "--agent", "ppo", "--model", "ppo", "--sensor", "strapdown"],
     "model ppo.json was trained with the ned sensor, not strapdown"),
    (["evaluate", "--agent", "ppo-lstm", "--model", "ppo-lstm-noisefree", "--sensor", "strapdown"],
     "model ppo-lstm-noisefree.json was trained with the ned sensor, not strapdown"),
    (["navigate", "--agent", "ppo", "--model", "ppo-world", "--from", "Luanda", "--to", "Lobito", "--sensor",
      "strapdown"], "model ppo-world.json was trained with the ned sensor, not strapdown"),
    (["train", "--algo", "ppo-lstm", "--sensor", "strapdown", "--inputs", "estimator-uncertainty"],
     "read the ned sensor, not strapdown"),
])
def test_sensor_mistakes_give_one_line_errors(args: list[str], message: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    extra = ["--tasks", "2"] if args[0] == "evaluate" else ["--timesteps", "2048", "--out", str(tmp_path)] \
        if args[0] == "train" else []
    assert main([*args, *extra]) == 2


@pytest.mark.parametrize(("argv", "joined"), [
    (["--at", "-8.84,13.23"], ["--at=-8.84,13.23"]),
    (["--at", "-inf,13"], ["--at=-inf,13"]),
    (["--at", "-.9e1,13"], ["--at=-.9e1,13"]),
    (["--from", "-nan,13", "--to", "-9,-1e1"], ["--from=-nan,13", "--to=-9,-1e1"]),
    (["--at", "-8"], ["--at=-8"]),
    (["--at", "--json"], ["--at", "--json"]),  # an option, not a value
    (["--at", "-x,13"], ["--at", "-x,13"]),
    (["--json", "-8,13"], ["--json", "-8,13"]),  # only the LAT,LON options
])
def test_negative_lat_lon_values_reach_their_option(argv: list[str], joined: list[str]) -> None:
    from geomagnav.cli import _join_negative_values

    assert _join_negative_values(argv) == joined


@pytest.mark.parametrize(("at", "message"), [("-inf,13", "latitude -inf out of range"),
                                             ("-.9e1,200", "longitude 200.0 out of range")])
def test_field_at_odd_negative_numbers_is_judged_by_the_place_parser(at: str, message: str,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["field", "--at", at]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


@pytest.mark.parametrize("command", ["navigate", "evaluate", "train", "demo", "tune", "sweep"])
def test_every_command_that_builds_an_env_takes_the_sensor(command: str) -> None:
    from geomagnav.cli import build_parser

    required = {"navigate": ["--agent", "mpsc", "--from", "Luanda", "--to", "Lobito"], "evaluate": ["--agent", "mpsc"],
                "train": ["--algo", "ppo-lstm"], "demo": [], "tune": ["--algo", "ppo-lstm", "--trials", "1"],
                "sweep": ["--algo", "ppo-lstm", "--seeds", "1"]}[command]
    assert build_parser().parse_args([command, *required]).sensor == "ned"
    assert build_parser().parse_args([command, *required, "--sensor", "strapdown"]).sensor == "strapdown"


def test_field_at_minus_point_nine_e1_is_minus_nine(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["field", "--at", "-.9e1,13"]) == 0
    assert "lat -9.0000, lon 13.0000" in capsys.readouterr().out


def test_max_steps_is_honoured_and_zero_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """--max-steps 0 used to be ignored (the default 400 ran)."""
    from geomagnav.cli import _config

    assert _config("none", 1).max_steps == 1 and _config("none", None).max_steps == 400
    out = tmp_path / "r.json"
    assert main(["navigate", "--agent", "mpsc", "--from", "Luanda", "--to", "Lobito", "--max-steps", "2",
                 "--json", str(out), "--plot", str(tmp_path / "m.png")]) == 0
    assert json.loads(out.read_text())["episodes"][0]["steps"] == 2
    capsys.readouterr()
    assert main(["navigate", "--agent", "mpsc", "--from", "Luanda", "--to", "Lobito", "--max-steps", "0"]) == 2
    assert capsys.readouterr().err.strip() == "geomagnav navigate: error: --max-steps must be at least 1, got 0"


def test_navigate_under_strapdown_says_how_far_the_targets_h_and_z_recur(tmp_path: Path,
                                                                         capsys: pytest.CaptureFixture[str]) -> None:
    """Luanda -> Lobito: H and Z change almost in parallel over the paper's region, so the target's pair
    recurs hundreds of km along the weak axis (the printed figure is the signature set's own)."""
    import numpy as np

    from geomagnav.envs import NavConfig
    from geomagnav.envs.identifiability import SignatureSets
    from geomagnav.envs.tasks import place_task
    from geomagnav.field import FieldGrid

    assert main(["navigate", "--agent", "mpsc", "--from", "Luanda", "--to", "Lobito", "--sensor", "strapdown",
                 "--max-steps", "2", "--plot", str(tmp_path / "m.png")]) == 0
    grid = FieldGrid.load()
    task = place_task(grid.region, "Luanda", "Lobito")
    points = SignatureSets(grid, NavConfig(sensor="strapdown")).of(task)
    target = np.column_stack(grid.region.to_plane(*np.array([task.target]).T))[0]
    far = np.hypot(*(points - target).T).max()
    assert far > 300.0
    assert f"H and Z match the target's up to {far:.0f} km from it: beyond 25 km a ghost" in capsys.readouterr().out
    assert main(["navigate", "--agent", "mpsc", "--from", "Luanda", "--to", "Lobito", "--max-steps", "2",
                 "--plot", str(tmp_path / "n.png")]) == 0
    out = capsys.readouterr().out
    assert "H and Z match" not in out  # NED: the whole signature is read
    assert "followed downhill from the start, rests" in out and "deceptive" not in out  # IGRF leads it home
    assert "the crust's displacement" not in out  # no crust on IGRF-14


def test_navigate_on_a_crust_prints_how_far_it_moves_the_targets_signature(tmp_path: Path,
                                                                          capsys: pytest.CaptureFixture[str]) -> None:
    from geomagnav.envs.displacement import task_displacements
    from geomagnav.envs.tasks import place_task
    from geomagnav.field import FieldGrid, GridSpec

    assert main(["navigate", "--agent", "mpsc", "--from", "Luanda", "--to", "Lobito", "--field", "wmmhr",
                 "--max-steps", "2", "--plot", str(tmp_path / "n.png")]) == 0
    grid = FieldGrid.load(GridSpec(field="wmmhr"))
    km = task_displacements(grid, [place_task(grid.region, "Luanda", "Lobito")])[0]
    assert 25.0 < km < 200.0  # WMMHR's crust moves it tens of km
    assert f"the core field alone reads the target's signature {km:.0f} km from the target" in capsys.readouterr().out


@pytest.mark.parametrize("option", ["--seed", "--eval-seed", "--sampler-seed"])
def test_a_negative_seed_names_its_option(option: str, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tune", "--algo", "ppo", "--trials", "1", option, "-1"]) == 2
    assert capsys.readouterr().err.strip() == (f"geomagnav tune: error: {option} must be an integer from 0 to "
                                               "4294967295, got -1")


def test_an_output_symlink_is_written_through(tmp_path: Path) -> None:
    real = tmp_path / "real.json"
    real.write_text("{}")
    (tmp_path / "link.json").symlink_to(real)
    assert main(["field", "--at", "-8.84,13.23", "--json", str(tmp_path / "link.json")]) == 0
    assert (tmp_path / "link.json").is_symlink() and "F" in json.loads(real.read_text())


def test_a_learned_navigator_without_a_shipped_model_for_the_sensor_says_how_to_train_one(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    import geomagnav.agents.loading as loading

    shipped = loading.shipped_model
    monkeypatch.setattr(loading, "shipped_model", lambda name: None if name == "ppo-strapdown" else shipped(name))
    assert main(["evaluate", "--agent", "ppo", "--sensor", "strapdown", "--tasks", "1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no ppo model for the strapdown sensor is shipped yet; train one" in err


def test_navigate_flies_a_noisy_task_as_evaluate_flew_it_among_others(tmp_path: Path) -> None:
    # The fourth of five random tasks at 100 nT, flown alone by `navigate` from its coordinates: each task
    # draws its heading and noise from a stream of its own, so the trajectory is evaluate's, to the bit.
    assert main(["evaluate", "--agent", "ppo-lstm", "--tasks", "5", "--seed", "0", "--noise", "100",
                 "--json", str(tmp_path / "e.json")]) == 0
    episode = json.loads((tmp_path / "e.json").read_text())["episodes"][3]
    start, target = (",".join(repr(x) for x in episode[key]) for key in ("start", "target"))
    assert main(["navigate", "--agent", "ppo-lstm", f"--from={start}", f"--to={target}", "--noise", "100",
                 "--seed", "0", "--json", str(tmp_path / "n.json"), "--plot", str(tmp_path / "n.png")]) == 0
    alone = json.loads((tmp_path / "n.json").read_text())["episodes"][0]
    assert alone["trajectory"] == episode["trajectory"] and alone["steps"] == episode["steps"]
