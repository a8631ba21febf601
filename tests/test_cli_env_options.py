"""--region, --crs and --date (cli.add_env_options / env_grid / env_config) end to end: a small
region far from the paper's, a region built around a pair, the JSON's "env", one-line errors."""

from __future__ import annotations

import json
import shlex
from datetime import date
from pathlib import Path

import pytest

from geomagnav.cli import build_parser, env_grid, main, training_nav
from geomagnav.envs import NavConfig
from geomagnav.experiments.recipe import env_options
from geomagnav.field import GridSpec, Region

#: What ``"env"`` records of an undisturbed env (issue 17: the external variation, speed and bias).
NO_DISTURBANCE = {"external": "none", "speed_m_s": 2.0, "bias_nT": [0.0, 0.0, 0.0]}

#: A small region in the western Alps (2° × 2°): its grid builds in a fraction of a second.
ALPS = "45,47,6,8"


@pytest.fixture(autouse=True)
def _fresh_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Every test builds its grids afresh in its own cache folder."""
    monkeypatch.setenv("GEOMAGNAV_CACHE_DIR", str(tmp_path / "cache"))


def test_mpsc_navigates_a_short_task_in_a_far_away_region(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "nav.json"
    assert main(["navigate", "--agent", "mpsc", "--region", ALPS, "--from", "45.5,6.5", "--to", "46.0,7.3",
                 "--date", "2020-06-01", "--json", str(out), "--plot", str(tmp_path / "nav.png")]) == 0
    doc = json.loads(out.read_text())
    assert doc["env"] == {"region": [45.0, 47.0, 6.0, 8.0], "crs": "EPSG:32632", "date": "2020-06-01",
                          "height_km": 0.0, "sensor": "ned", "field": "igrf14", **NO_DISTURBANCE}
    (episode,) = doc["episodes"]
    assert episode["success"] and episode["final_error_km"] < 5.0
    assert 80 < episode["straight_km"] < 90  # 45.5°N 6.5°E to 46°N 7.3°E: 83 km on the ellipsoid
    lat, lon = episode["trajectory"][-1]
    assert 45.9 < lat < 46.1 and 7.2 < lon < 7.4
    assert "region 45°N–47°N, 6°E–8°E on EPSG:32632" in capsys.readouterr().out


def test_navigate_builds_a_region_around_a_pair_outside_the_paper_region(tmp_path: Path,
                                                                        capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "nav.json"
    assert main(["navigate", "--agent", "mpsc", "--from", "-33.87,151.21", "--to", "-34.6,150.5",
                 "--json", str(out), "--plot", str(tmp_path / "nav.png")]) == 0  # Sydney to the Southern Highlands
    doc = json.loads(out.read_text())
    lat_min, lat_max, lon_min, lon_max = doc["env"]["region"]
    assert doc["env"]["crs"] == "EPSG:32756"  # the UTM zone of the region's centre, south
    assert lat_min < -34.6 - 1.8 and lat_max > -33.87 + 1.8 and lon_min < 150.5 - 2.1 and lon_max > 151.21 + 2.1
    assert doc["episodes"][0]["success"]
    # A pair inside the paper's region keeps the paper's region.
    assert env_grid(build_parser().parse_args(["navigate", "--agent", "mpsc", "--from", "Luanda", "--to", "Lobito"]),
                    [(-8.84, 13.23), (-12.36, 13.54)]) == GridSpec()


@pytest.mark.parametrize(("options", "crs", "field"), [(["--crs", "epsg:32631"], "EPSG:32631", "igrf14"),
                                                        (["--field", "wmmhr"], "EPSG:32632", "wmmhr")])
def test_evaluate_json_records_the_env(options: list[str], crs: str, field: str, tmp_path: Path) -> None:
    out = tmp_path / "ev.json"
    assert main(["evaluate", "--agent", "mpsc", "--region", ALPS, *options, "--tasks", "2",
                 "--max-steps", "20", "--json", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["env"] == {"region": [45.0, 47.0, 6.0, 8.0], "crs": crs, "date": "2025-01-01",
                          "height_km": 0.0, "sensor": "ned", "field": field, **NO_DISTURBANCE}
    region = Region(45.0, 47.0, 6.0, 8.0)
    assert all(region.contains(*ep["start"]) and region.contains(*ep["target"]) for ep in doc["episodes"])


def test_field_at_a_point_far_away_builds_a_region_around_it(tmp_path: Path) -> None:
    out = tmp_path / "f.json"
    assert main(["field", "--at", "45,7", "--date", "2020-06-01", "--json", str(out)]) == 0
    from geomagnav.field import igrf_ned

    data = json.loads(out.read_text())
    ref = igrf_ned(45.0, 7.0, 0.0, date(2020, 6, 1))
    assert data["X"] == pytest.approx(ref[0], abs=0.05) and data["Z"] == pytest.approx(ref[2], abs=0.05)
    assert data["date"] == "2020-06-01" and data["Z"] > 0  # north of the dip equator


@pytest.mark.parametrize("changes", [
    {"region": Region(45.0, 47.0, 6.0, 8.0)}, {"region": Region(45.0, 47.0, 6.0, 8.0, "EPSG:32631")},
    {"region": Region(-15, -5, 10, 20, "EPSG:32733"), "when": date(2020, 6, 1)},
    {"region": Region(-33.25, -31.5, 150.12345678, 151.0)},
    {"field": "wmmhr"}, {"region": Region(45.0, 47.0, 6.0, 8.0), "when": date(2027, 3, 1), "field": "wmmhr"},
])
def test_a_cards_train_options_rebuild_its_region(changes: dict) -> None:
    nav = NavConfig().replace(noise="100", grid=GridSpec(**changes))
    args = build_parser().parse_args(["train", "--algo", "ppo-lstm", *shlex.split(env_options(nav))])
    assert training_nav(args) == nav


@pytest.mark.parametrize("changes", [
    {"external": "quiet"}, {"external": "storm", "speed_m_s": 1.25}, {"bias_nT": (200.0, 200.0, 200.0)},
    {"bias_nT": (10.0, 0.0, 2.5), "speed_m_s": 7.0},
])
def test_a_cards_train_options_rebuild_its_disturbances(changes: dict) -> None:
    nav = NavConfig().replace(noise="100", **changes)
    args = build_parser().parse_args(["train", "--algo", "ppo-lstm", *shlex.split(env_options(nav))])
    assert training_nav(args) == nav


def test_evaluate_json_records_the_disturbances(tmp_path: Path) -> None:
    out = tmp_path / "ev.json"
    assert main(["evaluate", "--agent", "mpsc", "--region", ALPS, "--tasks", "2", "--max-steps", "20",
                 "--external", "storm", "--speed", "1.5", "--bias", "10,20,30", "--json", str(out)]) == 0
    env = json.loads(out.read_text())["env"]
    assert (env["external"], env["speed_m_s"], env["bias_nT"]) == ("storm", 1.5, [10.0, 20.0, 30.0])


COMMANDS = {
    "field": [],
    "navigate": ["--agent", "mpsc", "--from", "45.5,6.5", "--to", "46,7"],
    "evaluate": ["--agent", "mpsc", "--tasks", "2"],
    "train": ["--algo", "ppo-lstm", "--timesteps", "10"],
    "demo": [],
    "tune": ["--algo", "ppo-lstm", "--trials", "1"],
    "sweep": ["--algo", "ppo-lstm", "--seeds", "1"],
}
BAD = [
    (["--region", "71,75,0,10"], "outside ±70°"), (["--region", "-75,-65,0,10"], "outside ±70°"),
    (["--region", "47,45,6,8"], "inverted"), (["--region", "45,47,8,8"], "empty"),
    (["--region", "0,10,0,25"], "at most 20°"), (["--region", "0,10,175,185"], "longitude"),
    (["--region", "45,47,6"], "LAT_MIN,LAT_MAX,LON_MIN,LON_MAX"), (["--region", "a,b,c,d"], "LAT_MIN"),
    (["--crs", "EPSG:99999"], "unknown CRS"), (["--crs", "utm33"], "EPSG:N"),
    (["--crs", "EPSG:4326"], "not a projected CRS"), (["--region", ALPS, "--crs", "EPSG:32618"], "distorts"),
    (["--date", "2031-01-01"], "outside IGRF-14"), (["--date", "1899-12-31"], "outside IGRF-14"),
    (["--date", "2025-02-30"], "YYYY-MM-DD"), (["--date", "20250101"], "YYYY-MM-DD"),
    (["--field", "foo"], "argument --field: invalid choice: 'foo'"), (["--field", "IGRF14"], "invalid choice"),
    (["--field", "wmmhr", "--date", "2024-11-12"], "outside WMMHR2025's span"),
    (["--field", "wmmhr", "--date", "2030-01-01"], "outside WMMHR2025's span"),
]


def _assert_one_line_error(command: str, options: list[str], message: str, tmp_path: Path,
                           capsys: pytest.CaptureFixture[str]) -> None:
    argv = [command, *COMMANDS[command], *options]
    if command in ("train", "demo", "tune", "sweep"):
        argv += ["--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"geomagnav {command}: error:") and err.count("\n") == 1 and message in err


@pytest.mark.parametrize("command", list(COMMANDS))
@pytest.mark.parametrize(("options", "message"), BAD)
def test_bad_env_options_give_one_line_errors(command: str, options: list[str], message: str, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    _assert_one_line_error(command, options, message, tmp_path, capsys)


@pytest.mark.parametrize(("pair", "message"), [
    (("0,0", "0,30"), "at most 20°"),  # 3340 km apart along the equator
    (("75,0", "69,1"), "outside ±70°"),
])
def test_navigate_refuses_pairs_no_region_holds(pair: tuple[str, str], message: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["navigate", "--agent", "mpsc", "--from", pair[0], "--to", pair[1]]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_train_world_and_a_region_are_one_line_exit_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["train", "--algo", "ppo-lstm", "--world", "--region=45,47,6,8", "--timesteps", "8",
                 "--out", str(tmp_path / "w")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--world trains on the world's training regions" in err


# ---------------------------------------------------------------------- --field (issue 17)
def test_field_at_prints_the_wmmhr_elements_and_its_crust(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "f.json"
    assert main(["field", "--field", "wmmhr", "--region", ALPS, "--at", "46,7", "--json", str(out)]) == 0
    from geomagnav.field import wmmhr_ned
    from geomagnav.field.wmmhr import WMMHR_CORE_DEGREE

    data = json.loads(out.read_text())
    ref = wmmhr_ned(46.0, 7.0, 0.0, date(2025, 1, 1))
    assert [data[k] for k in "XYZ"] == pytest.approx(ref, abs=0.05) and data["field"] == "wmmhr"
    printed = capsys.readouterr().out
    assert printed.startswith("WMMHR2025 at lat 46.0000, lon 7.0000") and "F =" in printed
    crust = wmmhr_ned(46.0, 7.0, 0.0, date(2025, 1, 1), n_min=WMMHR_CORE_DEGREE + 1)
    assert f"of which the crust (degrees 16-133): X {crust[0]:+.3f}" in printed


def test_field_plot_on_wmmhr_also_draws_the_crust(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plot = tmp_path / "maps.png"
    assert main(["field", "--field", "wmmhr", "--region", ALPS, "--plot", str(plot)]) == 0
    crust = tmp_path / "maps-crust.png"
    assert plot.read_bytes()[:4] == crust.read_bytes()[:4] == b"\x89PNG"
    assert f"wrote {crust}" in capsys.readouterr().out
    assert main(["field", "--region", ALPS, "--plot", str(tmp_path / "igrf.png")]) == 0  # IGRF-14: no crust
    assert sorted(p.name for p in tmp_path.glob("*.png")) == ["igrf.png", "maps-crust.png", "maps.png"]
    (tmp_path / "dir-crust.png").mkdir()  # the crust's map is checked before any work, like --plot
    assert main(["field", "--field", "wmmhr", "--region", ALPS, "--plot", str(tmp_path / "dir.png")]) == 2
    assert "the crust map of --plot" in capsys.readouterr().err and not (tmp_path / "dir.png").exists()


@pytest.mark.parametrize("command", list(COMMANDS))
def test_every_command_that_builds_an_env_takes_the_field(command: str) -> None:
    assert build_parser().parse_args([command, *COMMANDS[command]]).field == "igrf14"
    args = build_parser().parse_args([command, *COMMANDS[command], "--field", "wmmhr"])
    assert env_grid(args).field == "wmmhr"


def test_a_cards_train_options_rebuild_its_heading_reference() -> None:
    nav = NavConfig(sensor="heading-ref", heading_error_deg=0.3).replace(noise="100")
    assert env_options(nav) == " --noise 100 --sensor heading-ref --heading-error 0.3"
    args = build_parser().parse_args(["train", "--algo", "ppo-lstm", *shlex.split(env_options(nav))])
    assert training_nav(args) == nav


def test_evaluate_json_records_the_heading_error(tmp_path: Path) -> None:
    out = tmp_path / "ev.json"
    assert main(["evaluate", "--agent", "mpsc", "--region", ALPS, "--tasks", "2", "--max-steps", "20",
                 "--sensor", "heading-ref", "--heading-error", "0.3", "--json", str(out)]) == 0
    env = json.loads(out.read_text())["env"]
    assert (env["sensor"], env["heading_error_deg"], env["heading_drift_km"]) == ("heading-ref", 0.3, 100.0)


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "field"])
@pytest.mark.parametrize(("options", "message"), [
    (["--heading-error", "0.3"], "a heading error needs a sensor with a heading reference (heading-ref), not ned"),
    (["--sensor", "heading-ref", "--heading-error", "-1"], "--heading-error expects degrees from 0 to 30, got '-1'"),
    (["--sensor", "heading-ref", "--heading-error", "one"], "--heading-error expects degrees from 0 to 30"),
    (["--sensor", "compass"], "unknown sensor 'compass': use 'ned', 'strapdown', 'heading-ref'"),
])
def test_bad_heading_reference_options_give_one_line_errors(command: str, options: list[str], message: str,
                                                            tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    _assert_one_line_error(command, options, message, tmp_path, capsys)
