"""Every command × every class of bad input: exit status 2, one line on stderr, no traceback, no file
changed — refused before any work (each case runs in-process in well under a second)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from geomagnav.agents.loading import shipped_model
from geomagnav.cli import main

Build = Callable[[Path], list[str]]

#: A valid invocation of each command (small sizes; cwd is the test's tmp folder); a case appends to it
#: (argparse keeps the last value of an option given twice).
BASE: dict[str, list[str]] = {
    "field": ["field", "--at", "-8.84,13.23"],
    "navigate": ["navigate", "--agent", "mpsc", "--from", "Luanda", "--to", "Lobito", "--plot", "map.png"],
    "evaluate": ["evaluate", "--agent", "mpsc", "--tasks", "2"],
    "train": ["train", "--algo", "ppo-lstm", "--timesteps", "64", "--out", "run"],
    "reproduce": ["reproduce", "--quick", "--seeds", "1", "--tasks", "2", "--decision-tasks", "2", "--out", "rep"],
    "tune": ["tune", "--algo", "ppo-lstm", "--trials", "1", "--timesteps", "64", "--out", "study",
             "--storage", "sqlite:///study.db", "--eval-tasks", "2"],
    "sweep": ["sweep", "--algo", "ppo-lstm", "--seeds", "1", "--timesteps", "64", "--out", "study",
              "--storage", "sqlite:///study.db", "--eval-tasks", "2"],
    "export": ["export", "--onnx", "pair.onnx"],
    "bench": ["bench", "--suite", "field"],
    "demo": ["demo", "--out", "demo"],
}
#: The options naming a file each command writes, and the folder options.
OUTPUT_FILES = {"field": ["--json", "--plot"], "navigate": ["--json", "--plot"], "evaluate": ["--json", "--plot"],
                "reproduce": ["--json"], "tune": ["--json"], "sweep": ["--json"], "export": ["--onnx"],
                "bench": ["--json"]}
OUTPUT_FOLDERS = {"train": "--out", "reproduce": "--out", "tune": "--out", "sweep": "--out", "demo": "--out"}


def _setup(tmp: Path) -> None:
    """The inputs and obstacles every case may name, inside ``tmp`` (the snapshot covers them)."""
    (tmp / "dir").mkdir()
    (tmp / "file").write_text("a file\n")
    os.mkfifo(tmp / "fifo")
    (tmp / "dangling").symlink_to(tmp / "nowhere")
    task = {"start": [-8.84, 13.23], "target": [-12.35, 13.55]}
    (tmp / "tasks.json").write_text(json.dumps({"tasks": [task]}))
    (tmp / "same.json").write_text(json.dumps({"tasks": [task, {"start": task["start"], "target": task["start"]}]}))
    (tmp / "nested.json").write_text("[" * 100_000 + "]" * 100_000)
    (tmp / "bad.yaml").write_text("ppo: {gamma: [0.9\n")
    (tmp / "python.yaml").write_text("ppo: !!python/object/apply:os.system ['touch pwned']\n")
    models = tmp / "models"
    models.mkdir()
    pair = shipped_model("ppo-lstm")
    assert pair is not None
    members = json.loads(pair.read_text())["members"]
    for card in (pair, *(pair.with_name(m) for m in members.values()), shipped_model("ppo")):
        shutil.copy(card, models)
        if "weights" in (data := json.loads(card.read_text())):
            shutil.copy(card.with_name(data["weights"]), models)
    card = json.loads(pair.read_text())
    gates = {"gate-text": {"threshold_nT": "ten"}, "gate-list": [10], "gate-nan": {"threshold_nT": float("nan")},
             "gate-negative": {"threshold_nT": -5}, "gate-step": {"decide_at_step": 2.5}}
    for name, gate in gates.items():
        (models / f"{name}.json").write_text(json.dumps({**card, "gate": gate}))
    for file in ("ppo-lstm-noisefree.json", "ppo-lstm-noisefree.safetensors"):  # a real card, out of bounds
        shutil.copy(models / file, tmp)
    (models / "escape.json").write_text(json.dumps({**card, "members": {**members,
                                                                        "quiet": "../ppo-lstm-noisefree.json"}}))
    ppo = json.loads((models / "ppo.json").read_text())
    (models / "ppo-wrong-inputs.json").write_text(json.dumps({**ppo, "inputs": "navigator-features"}))


def _cases() -> list[tuple[str, str, Build]]:
    cases: list[tuple[str, str, Build]] = []

    def add(command: str, what: str, extra: Build) -> None:
        cases.append((command, what, extra))

    for command, options in OUTPUT_FILES.items():
        for option in options:
            for what, value in (("a directory", "dir"), ("under a file", "file/x"), ("a fifo", "fifo"),
                                ("a dangling symlink", "dangling")):
                add(command, f"{option} {what}", lambda t, o=option, v=value: [o, v])
    for command, option in OUTPUT_FOLDERS.items():
        for what, value in (("a file", "file"), ("under a file", "file/run"), ("a fifo", "fifo")):
            add(command, f"{option} {what}", lambda t, o=option, v=value: [o, v])
    # outputs that are inputs
    add("evaluate", "--json = --tasks-file",
        lambda t: ["--drop", "--tasks", "--tasks-file", "tasks.json", "--json", "tasks.json"])
    add("evaluate", "--plot = --model's weights",
        lambda t: ["--agent", "ppo", "--model", "models/ppo.json", "--plot", "models/ppo.safetensors"])
    add("navigate", "--json = --model", lambda t: ["--agent", "ppo", "--model", "models/ppo.json",
                                                   "--json", "models/ppo.json"])
    add("export", "--onnx = a pair member's weights",
        lambda t: ["--model", "models/ppo-lstm.json", "--onnx", "models/ppo-lstm-noisefree.safetensors"])
    add("tune", "--json = --config", lambda t: ["--config", "bad.yaml", "--json", "bad.yaml"])
    add("evaluate", "--json = --plot", lambda t: ["--json", "out.x", "--plot", "out.x"])
    # defaults under a file (a read-only or blocked working folder)
    for command in ("navigate", "train", "demo", "reproduce", "tune"):
        strip = {"navigate": "--plot", "train": "--out", "demo": "--out", "reproduce": "--out", "tune": "--out"}
        add(command, "default output under a file 'results'", lambda t, s=strip[command]: ["--drop", s])
    # numbers
    for command in ("navigate", "evaluate", "train", "tune", "sweep"):
        add(command, "--seed -1", lambda t: ["--seed", "-1"])
        add(command, "--noise 1e40", lambda t: ["--noise", "1e40"])
    add("tune", "--sampler-seed -1", lambda t: ["--sampler-seed", "-1"])
    add("sweep", "--eval-seed 2**40", lambda t: ["--eval-seed", str(2**40)])
    for command in ("navigate", "evaluate"):
        add(command, "--max-steps 0", lambda t: ["--max-steps", "0"])
        add(command, "--max-steps -3", lambda t: ["--max-steps", "-3"])
    add("evaluate", "--tasks 1000000000", lambda t: ["--tasks", "1000000000"])
    add("navigate", "--max-steps 10**20", lambda t: ["--max-steps", str(10**20)])
    add("train", "--noise-scales 1e40", lambda t: ["--noise", "100", "--noise-scales", "0,1e40"])
    add("reproduce", "--tasks 1000000000", lambda t: ["--tasks", "1000000000"])
    add("reproduce", "--decision-tasks 0", lambda t: ["--decision-tasks", "0"])
    add("reproduce", "--world --disturbances", lambda t: ["--world", "--disturbances"])
    add("reproduce", "--disturbances --tasks 0", lambda t: ["--disturbances", "--tasks", "0"])
    for command in ("tune", "sweep"):
        add(command, "--eval-tasks 1000000000", lambda t: ["--eval-tasks", "1000000000"])
    # disturbances (issue 17): every row on evaluate, a bad model name on every other command that builds an env
    for what, value in (("--external foo", "foo"),):
        for command in ("navigate", "evaluate", "train", "demo", "tune", "sweep"):
            add(command, what, lambda t, v=value: ["--external", v])
    for option, value in (("--speed", "0"), ("--speed", "-1"), ("--speed", "nan"), ("--speed", "inf"),
                          ("--speed", "1e40"), ("--speed", "fast"), ("--bias", "x"), ("--bias", "1,2"),
                          ("--bias", "1,2,3,4"), ("--bias", "-5"), ("--bias", "5,-5,5"), ("--bias", "nan"),
                          ("--bias", "1e40")):
        add("evaluate", f"{option} {value}", lambda t, o=option, v=value: [o, v])
    add("train", "--bias -200", lambda t: ["--bias", "-200"])
    add("field", "--at -inf,13", lambda t: ["--at", "-inf,13"])
    add("field", "--at -.9e1,200", lambda t: ["--at", "-.9e1,200"])
    add("navigate", "--from -nan,13", lambda t: ["--from", "-nan,13"])
    # the field model (issue 17): every command that builds a field takes --field
    for command in ("field", "navigate", "evaluate", "train", "demo", "tune", "sweep"):
        add(command, "--field foo", lambda t: ["--field", "foo"])
        add(command, "--date before --field wmmhr's span", lambda t: ["--field", "wmmhr", "--date", "2020-06-01"])
    # input files
    for command in ("train", "tune", "sweep"):
        add(command, "--config malformed YAML", lambda t: ["--config", "bad.yaml"])
        add(command, "--config !!python tag", lambda t: ["--config", "python.yaml"])
        add(command, "--config a directory", lambda t: ["--config", "dir"])
    add("evaluate", "--tasks-file nested brackets", lambda t: ["--drop", "--tasks", "--tasks-file", "nested.json"])
    add("evaluate", "--tasks-file /dev/zero", lambda t: ["--drop", "--tasks", "--tasks-file", "/dev/zero"])
    add("evaluate", "--tasks-file a directory", lambda t: ["--drop", "--tasks", "--tasks-file", "dir"])
    add("evaluate", "--tasks-file start == target", lambda t: ["--drop", "--tasks", "--tasks-file", "same.json"])
    add("navigate", "start == target", lambda t: ["--to", "Luanda", "--from", "Luanda"])
    for gate in ("gate-text", "gate-list", "gate-nan", "gate-negative", "gate-step", "escape"):
        add("evaluate", f"--model {gate}", lambda t, g=gate: ["--agent", "ppo-lstm", "--model", f"models/{g}.json"])
    add("export", "--model gate-nan", lambda t: ["--model", "models/gate-nan.json"])
    add("navigate", "--model escape", lambda t: ["--agent", "ppo-lstm", "--model", "models/escape.json"])
    add("evaluate", "--model inputs ≠ weights",
        lambda t: ["--agent", "ppo", "--model", "models/ppo-wrong-inputs.json"])
    add("evaluate", "--model /dev/zero", lambda t: ["--agent", "ppo", "--model", "/dev/zero"])
    for command in ("field", "navigate", "evaluate"):
        add(command, "GEOMAGNAV_CACHE_DIR under a file", lambda t: ["--cache", "file/cache"])
    # usage errors argparse finds: one line too, pointing at --help
    for command in BASE:
        add(command, "an unknown option", lambda t: ["--bogus", "1"])
    add("evaluate", "--tasks not an integer", lambda t: ["--tasks", "many"])
    add("train", "--algo not a choice", lambda t: ["--algo", "dqn"])
    add("navigate", "--from without a value", lambda t: ["--from"])
    return cases


CASES = _cases()


#: Options whose refusal must name them (outputs and numbers; a bad input file is named by its path).
NAMED = {"--json", "--plot", "--onnx", "--out", "--seed", "--sampler-seed", "--eval-seed", "--max-steps", "--tasks",
         "--eval-tasks", "--decision-tasks", "--field", "--external", "--speed", "--bias"}


def _snapshot(root: Path) -> dict[str, str]:
    out = {}
    for p in sorted(root.rglob("*")):
        st = os.lstat(p)
        kind = "link:" + os.readlink(p) if p.is_symlink() else "dir" if p.is_dir() else "fifo" if p.is_fifo() \
            else hashlib.sha256(p.read_bytes()).hexdigest()
        out[str(p.relative_to(root))] = f"{oct(st.st_mode)} {kind}"
    return out


def _argv(command: str, extra: list[str]) -> tuple[list[str], str | None]:
    argv, cache = list(BASE[command]), None
    while extra:
        key, value, *extra = extra if len(extra) > 1 else [*extra, None]
        if value is None:  # an option left without its value, last on the line
            argv.append(key)
            continue
        if key == "--drop":  # leave an option out: the command uses its default
            i = argv.index(value)
            del argv[i:i + 2]
        elif key == "--cache":
            cache = value
        else:
            argv += [key, value]
    return argv, cache


@pytest.mark.parametrize("command, what, extra", CASES, ids=[f"{c}: {w}" for c, w, _ in CASES])
def test_bad_input_is_one_line_exit_2_and_changes_nothing(command: str, what: str, extra: Build, tmp_path: Path,
                                                          monkeypatch: pytest.MonkeyPatch,
                                                          capsys: pytest.CaptureFixture[str]) -> None:
    _setup(tmp_path)
    monkeypatch.chdir(tmp_path)
    if what.startswith("default output"):
        (tmp_path / "results").write_text("a file where the results folder goes\n")
    argv, cache = _argv(command, extra(tmp_path))
    if cache is not None:
        monkeypatch.setenv("GEOMAGNAV_CACHE_DIR", str(tmp_path / cache))
    before = _snapshot(tmp_path)
    status = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.strip()]
    assert status == 2, err
    assert len(lines) == 1 and lines[0].startswith(f"geomagnav {command}: error: "), err
    option = what.split()[0]
    if option in NAMED:  # the message names the option at fault
        assert option in lines[0], err
    assert _snapshot(tmp_path) == before


def test_the_table_covers_every_command() -> None:
    from geomagnav.cli import build_parser

    commands = set(build_parser()._subparsers._group_actions[0].choices)  # type: ignore[union-attr]
    assert commands == set(BASE) == {c for c, _, _ in CASES}
