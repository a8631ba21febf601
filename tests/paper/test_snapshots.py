"""Snapshot selection ranks by the worse half (or the noise-free half) on the held-out tasks."""

from __future__ import annotations

from geomagnav.paper.ship import PROTOCOL_SEED
from geomagnav.paper.snapshots import SELECTION_SEED, score


def test_selection_never_uses_the_table2_tasks() -> None:
    assert SELECTION_SEED != PROTOCOL_SEED


def test_score_prefers_the_better_worse_half_then_spl() -> None:
    a = {"sr_none": 0.95, "spl_none": 0.8, "sr_100": 0.60, "spl_100": 0.3}
    b = {"sr_none": 0.90, "spl_none": 0.7, "sr_100": 0.70, "spl_100": 0.3}
    c = {"sr_none": 0.90, "spl_none": 0.8, "sr_100": 0.70, "spl_100": 0.3}
    assert max([a, b, c], key=score) is c
    assert max([a, b, c], key=lambda r: score(r, "none")) is a


def test_a_second_run_with_more_steps_goes_on_from_the_last_snapshot(tmp_path, monkeypatch) -> None:
    """Training and measuring are stand-ins here: the test is of the bookkeeping."""
    import json

    from geomagnav.envs import NavConfig
    from geomagnav.paper import snapshots

    asked: list[int] = []

    def fake_train(out, recipe, resume, progress):
        t = recipe.timesteps
        asked.append(t)
        (out / "m.safetensors").write_bytes(b"w")
        card = out / "ppo-lstm.json"
        card.write_text(json.dumps({"trained": {"timesteps": t}, "weights": "m.safetensors"}))
        return card

    quality = {100: 0.5, 200: 0.7, 300: 0.6, 400: 0.65}
    monkeypatch.setattr(snapshots, "train_ppo_lstm", fake_train)
    monkeypatch.setattr(snapshots, "measure_selection", lambda card, grid: dict.fromkeys(
        ("sr_none", "spl_none", "sr_100", "spl_100"), quality[json.loads(card.read_text())["trained"]["timesteps"]]))
    monkeypatch.setattr(snapshots.FieldGrid, "load", staticmethod(lambda *a, **k: None))
    snapshots.train_with_snapshots(tmp_path, 200, 100, 0, None, NavConfig(), "estimator-features")
    best = snapshots.train_with_snapshots(tmp_path, 400, 100, 0, None, NavConfig(), "estimator-features")
    assert asked == [100, 200, 300, 400]  # the second run did not train or measure 100 and 200 again
    rows = json.loads((tmp_path / "selection.json").read_text())
    assert [r["timesteps"] for r in rows] == [100, 200, 300, 400]
    assert json.loads(best.read_text())["selection"]["chosen"]["timesteps"] == 200
