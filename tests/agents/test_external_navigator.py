"""A navigator of another package: ``--agent package.module:factory`` and the ``geomagnav.navigators`` entry
point, in evaluate and in the world protocol (the example of docs/extending.md, examples/run_and_tumble.py)."""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import pytest

from geomagnav.agents.base import Navigator
from geomagnav.agents.referenced import BodyFromReference
from geomagnav.agents.registry import ENTRY_POINT_GROUP, external_navigators, make_navigator
from geomagnav.cli import main
from geomagnav.paper import world

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture
def on_path(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLES))


def test_a_module_factory_flies_in_evaluate(on_path: None, tmp_path: Path) -> None:
    """Run and tumble reaches 44 % of 50 noise-free tasks here; 20 tasks without a single arrival would be a
    broken navigator or plug-in path (chance ~1e-5)."""
    out = tmp_path / "ev.json"
    assert main(["evaluate", "--agent", "run_and_tumble:make", "--tasks", "20", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["agent"] == "run-and-tumble" and len(result["episodes"]) == 20
    assert sum(e["success"] for e in result["episodes"]) >= 1
    # the results file has exactly the fields docs/extending.md documents, at its schema version
    doc = (EXAMPLES.parent / "docs" / "extending.md").read_text().split("## Results files")[1].split("\n## ")[0]
    documented = set(re.findall(r"`([a-z_0-9]+)`", doc))
    assert result["schema_version"] == 1 and set(result) | set(result["episodes"][0]) == documented


def test_an_installed_entry_point_is_found_by_name(on_path: None, tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    dist = tmp_path / "tumble_plugin-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: tumble-plugin\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(f"[{ENTRY_POINT_GROUP}]\nrun-and-tumble = run_and_tumble:make\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert external_navigators()["run-and-tumble"] == "run_and_tumble:make"
    navigator = make_navigator("run-and-tumble", seed=3)
    assert isinstance(navigator, Navigator) and navigator.name == "run-and-tumble"
    with pytest.raises(ValueError, match=r"unknown agent 'tumble'; choose from ppo, .*run-and-tumble"):
        make_navigator("tumble")


def test_the_world_protocol_flies_it_where_it_reads_the_sensor(on_path: None, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """One region, both sensors, the core field and the crust: its rows under ned, none under strapdown (it
    reads NED)."""
    run_world = world.run_world
    monkeypatch.setattr(world, "run_world", lambda tasks, seed, navigators, on_row=None, models=None: run_world(
        tasks, seed, [n for n in navigators if n in ("mpsc", "run_and_tumble:make")], sensors=("ned", "strapdown"),
        noises=("none",), regions=("Iberia",), on_row=on_row, crust_noises=("none",)))
    assert main(["reproduce", "--world", "--quick", "--tasks", "3", "--agent", "run_and_tumble:make",
                 "--out", str(tmp_path)]) == 0
    rows = json.loads((tmp_path / "world.json").read_text())
    assert [(r["sensor"], r["field"], r["agent"]) for r in rows] == [
        ("ned", "igrf14", "mpsc"), ("ned", "igrf14", "run-and-tumble"), ("ned", "wmmhr", "mpsc"),
        ("ned", "wmmhr", "run-and-tumble"), ("strapdown", "igrf14", "mpsc"), ("strapdown", "wmmhr", "mpsc")]
    assert "--agent run_and_tumble:make" in (tmp_path / "WORLD.md").read_text()


class _NotANavigator:
    name = "thing"


class _SecretlyPrivileged(Navigator):
    name, privileged = "honest", True

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        raise AssertionError("never flown")


@pytest.mark.parametrize(("attr", "message"), [
    ("_NotANavigator", "returned _NotANavigator, not a geomagnav.agents.base.Navigator"),
    ("_SecretlyPrivileged", "privileged navigators, and only they, end in -oracle"),
])
def test_a_bad_plug_in_is_refused_in_one_line(attr: str, message: str, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    module = sys.modules[__name__]
    monkeypatch.setattr(module, "make_" + attr, lambda **kwargs: getattr(module, attr)(), raising=False)
    assert main(["evaluate", "--agent", f"{__name__}:make_{attr}", "--tasks", "2"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


@pytest.mark.parametrize(("argv", "message"), [
    (["evaluate", "--agent", "no_such_module:make", "--tasks", "2"], "cannot import no_such_module:make"),
    (["evaluate", "--agent", "run_and_tumble:RunAndTumble", "--tasks", "2"], "unexpected keyword argument"),
    (["evaluate", "--agent", "run_and_tumble:make", "--sensor", "strapdown", "--tasks", "2"],
     "run-and-tumble reads the ned sensor but the env's sensor is strapdown"),
    (["reproduce", "--agent", "mpsc"], "--agent adds a navigator to the world protocol: give --world too"),
])
def test_plug_in_mistakes_are_one_line_errors(argv: list[str], message: str, on_path: None, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    assert main([*argv, "--out", str(tmp_path)] if argv[0] == "reproduce" else argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err


def test_the_docs_show_the_example_as_it_is() -> None:
    example = (EXAMPLES / "run_and_tumble.py").read_text()
    assert example in (EXAMPLES.parent / "docs" / "extending.md").read_text()
    assert len(example.splitlines()) <= 30


class _HullReader(_SecretlyPrivileged):
    name, privileged, sensor = "hull-reader", False, "strapdown"


def make_hull_reader(**kwargs: object) -> Navigator:
    return _HullReader()


def test_a_strapdown_plug_in_flies_the_heading_reference_on_the_hull_reading() -> None:
    navigator = make_navigator(f"{__name__}:make_hull_reader", sensor="heading-ref")
    assert isinstance(navigator, BodyFromReference) and isinstance(navigator.inner, _HullReader)
    assert navigator.sensor == "heading-ref"
    assert not isinstance(make_navigator(f"{__name__}:make_hull_reader", sensor="strapdown"), BodyFromReference)
