"""DAgger from filter-oracle into the map-free PPO-LSTM actor (experiments.imitate)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from geomagnav.agents.ppo_lstm import PPOLSTMConfig
from geomagnav.agents.ppo_lstm.agent import PPOLSTMAgent
from geomagnav.agents.sb3_ppo import PPOConfig, SB3PPOPolicy
from geomagnav.envs import NavConfig
from geomagnav.envs.noise import parse_noise
from geomagnav.experiments.imitate import ImitationConfig, LSTMStudent, MLPStudent, collect, episodes, imitate
from geomagnav.experiments.recipe import Recipe
from geomagnav.experiments.train import training_env

SMALL = ImitationConfig(num_envs=16, steps=60, epochs_first=3, epochs=2, batch_episodes=8)
NOISY = NavConfig(noise=parse_noise("100"))


def _dagger(out: Path, timesteps: int, seed: int, nav: NavConfig, inputs: str, icfg: ImitationConfig = SMALL,
            resume: bool = False, algorithm: str = "ppo-lstm") -> Path:
    """DAgger by the recipe of these settings into ``out``; returns the card."""
    recipe = Recipe(algorithm=algorithm, timesteps=timesteps, seed=seed, nav=nav, inputs=inputs, imitation=icfg)
    return imitate(out, recipe, resume)


def _mse(agent: PPOLSTMAgent, x: np.ndarray, y: np.ndarray, starts: np.ndarray) -> float:
    state, err = None, []
    for t in range(len(x)):
        action, state = agent.predict(x[t], state, starts[t], deterministic=True)
        err.append(np.square(action - y[t]).sum(-1))
    return float(np.mean(err))


def test_the_student_learns_the_teachers_actions_on_unseen_flights() -> None:
    cfg = PPOLSTMConfig()
    rx, ry, rs, _ = collect(NOISY, "estimator-uncertainty", SMALL, seed=1, student=None)
    test = collect(NOISY, "estimator-uncertainty", SMALL, seed=2, student=None)
    torch.manual_seed(0)
    student = LSTMStudent(rx.shape[2], cfg, SMALL)
    student.obs_rms.update(rx.reshape(-1, rx.shape[2]).astype(np.float64))
    before = _mse(student.agent, *test[:3])
    data = episodes(rx, ry, rs)
    student.fit(data, 6 * len(data), np.random.default_rng(0))
    after = _mse(student.agent, *test[:3])
    assert after < 0.6 * before  # 0.41× here (0.41–0.58× over initial seeds 0–4)


def test_the_packed_student_batch_has_the_padded_ones_loss_and_gradients() -> None:
    # lstm_kernel numba (the episodes' real steps through the numba LSTM) against onednn (padded, masked)
    rx, ry, rs, _ = collect(NOISY, "estimator-uncertainty", SMALL, seed=1, student=None)
    batch = episodes(rx, ry, rs)[:SMALL.batch_episodes]
    assert len({len(e[0]) for e in batch}) > 1  # episodes of several lengths
    grads = {}
    for kernel in ("onednn", "numba"):
        torch.manual_seed(0)
        student = LSTMStudent(rx.shape[2], PPOLSTMConfig(lstm_kernel=kernel), SMALL)
        student.obs_rms.update(rx.reshape(-1, rx.shape[2]).astype(np.float64))
        loss, steps = student._batch_loss(batch)  # numba: the LSTM packed, torch heads
        loss.backward()
        grads[kernel] = (float(loss.detach()), steps, [p.grad.clone() for p in student.params])
        if kernel == "numba":  # and the fused call of fit
            student.optimizer.zero_grad()
            grads["fused"] = (*student._gradients(batch), [p.grad.clone() for p in student.params])
    loss_a, steps_a, grads_a = grads["onednn"]
    assert steps_a == sum(len(e[0]) for e in batch)
    for kernel in ("numba", "fused"):
        loss_b, steps_b, grads_b = grads[kernel]
        assert steps_b == steps_a
        # float32 sums over thousands of terms by two kernels: ~1e-6 of them (test_lstm_kernel's tolerance)
        assert abs(loss_b - loss_a) <= 1e-5 * loss_a
        for a, b in zip(grads_a, grads_b, strict=True):
            assert float((a - b).abs().max()) <= 1e-5 * float(a.abs().max()), kernel


def test_a_packed_batch_is_normalized_as_the_statistics_normalize() -> None:
    rx, ry, rs, _ = collect(NOISY, "estimator-uncertainty", SMALL, seed=1, student=None)
    batch = episodes(rx, ry, rs)[:SMALL.batch_episodes]
    student = LSTMStudent(rx.shape[2], PPOLSTMConfig(), SMALL)
    student.obs_rms.update(rx.reshape(-1, rx.shape[2]).astype(np.float64))
    x, y, batch_sizes = student._packed(batch)
    longest_first = sorted(batch, key=lambda e: -len(e[0]))
    rows = [(t, j) for t in range(len(batch_sizes)) for j in range(int(batch_sizes[t]))]
    raw = np.stack([longest_first[j][0][t] for t, j in rows])
    np.testing.assert_array_equal(x.numpy(), student.obs_rms.normalize(raw, student.clip_obs, student.norm_epsilon))
    np.testing.assert_array_equal(y.numpy(), np.stack([longest_first[j][1][t] for t, j in rows]))


def test_the_numba_pilot_flies_as_the_agent_acts() -> None:
    rng = np.random.default_rng(0)
    torch.manual_seed(0)
    student = LSTMStudent(7, PPOLSTMConfig(), SMALL)
    student.obs_rms.update(rng.normal(2.0, 3.0, (500, 7)))
    agent, pilot = student.agent, student.pilot
    assert type(pilot).__name__ == "NumbaActor"
    assert type(LSTMStudent(7, PPOLSTMConfig(lstm_kernel="onednn"), SMALL).pilot) is PPOLSTMAgent
    a_state = p_state = None
    for t in range(30):
        x = rng.normal(2.0, 3.0, (40, 7))
        start = np.ones(40, bool) if t == 0 else rng.random(40) < 0.1
        a, a_state = agent.predict(x, a_state, start)
        p, p_state = pilot.predict(x, p_state, start)
        assert p.shape == a.shape and p_state[0].shape == a_state[0].shape
        # the numba LSTM against torch's, float32, the rounding carried in the state over 30 steps
        np.testing.assert_allclose(p, a, atol=1e-5, rtol=0.0)
        for u, v in zip(p_state, a_state, strict=True):
            np.testing.assert_allclose(u, v, atol=1e-5, rtol=0.0)


def test_a_reused_env_collects_the_rounds_a_new_one_does() -> None:
    env = training_env(SMALL.num_envs, NOISY, "estimator-uncertainty")
    torch.manual_seed(0)
    flyer = LSTMStudent(env.obs_dim, PPOLSTMConfig(), SMALL).agent
    rounds = [(0, None), (1, flyer), (2, None)]
    reused = [collect(NOISY, "estimator-uncertainty", SMALL, seed, s, env=env) for seed, s in rounds]
    fresh = [collect(NOISY, "estimator-uncertainty", SMALL, seed, s) for seed, s in rounds]
    for a, b in zip(reused, fresh, strict=True):
        for u, v in zip(a, b, strict=True):
            np.testing.assert_array_equal(u, v)


def test_episodes_start_at_episode_starts() -> None:
    starts = np.zeros((6, 2), bool)
    starts[[0, 3], 0] = True
    starts[0, 1] = True
    x = np.arange(12, dtype=np.float32).reshape(6, 2, 1)
    cut = episodes(x, x, starts)
    assert [e[0][:, 0].tolist() for e in cut] == [[0, 2, 4], [6, 8, 10], [1, 3, 5, 7, 9, 11]]


def test_resumed_run_equals_an_uninterrupted_one(tmp_path: Path) -> None:
    steps = 2 * SMALL.num_envs * SMALL.steps
    whole = _dagger(tmp_path / "whole", steps, 0, NOISY, "estimator-uncertainty", icfg=SMALL)
    part = tmp_path / "part"
    _dagger(part, steps // 2, 0, NOISY, "estimator-uncertainty", icfg=SMALL)  # round 0 only
    resumed = _dagger(part, steps, 0, NOISY, "estimator-uncertainty", icfg=SMALL, resume=True)
    a = PPOLSTMAgent.load(whole.parent / "ppo-lstm.safetensors").policy.state_dict()
    b = PPOLSTMAgent.load(resumed.parent / "ppo-lstm.safetensors").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)
    card = json.loads(whole.read_text())
    assert card["trained"]["rounds"] == 2 and card["recipe"]["imitation"]["teacher"] == "filter-oracle"
    assert card["trained"]["command"].startswith("geomagnav train --algo ppo-lstm --teacher filter-oracle")
    assert "--noise 100" in card["trained"]["command"]


def test_a_student_started_from_a_model_fits_on_from_its_weights_and_input_statistics(tmp_path: Path) -> None:
    """``train --teacher T --init MODEL``: with a learning rate of 0 the run ends on MODEL's weights and input
    statistics exactly (copied, never recomputed), where a fresh student of the same seed ends elsewhere."""
    steps = SMALL.num_envs * SMALL.steps
    model = _dagger(tmp_path / "model", steps, 0, NOISY, "estimator-uncertainty")
    still = dataclasses.replace(SMALL, learning_rate=0.0)
    started = imitate(tmp_path / "started", Recipe(timesteps=steps, seed=1, nav=NOISY, inputs="estimator-uncertainty",
                                                   imitation=still, init=str(model)))
    fresh = _dagger(tmp_path / "fresh", steps, 1, NOISY, "estimator-uncertainty", icfg=still)
    a, b, c = (PPOLSTMAgent.load(card.parent / "ppo-lstm.safetensors") for card in (model, started, fresh))
    weights = a.policy.state_dict()
    assert all(torch.equal(weights[k], v) for k, v in b.policy.state_dict().items())
    assert not all(torch.equal(weights[k], v) for k, v in c.policy.state_dict().items())
    assert np.array_equal(a.obs_rms.mean, b.obs_rms.mean) and np.array_equal(a.obs_rms.var, b.obs_rms.var)
    assert f"--init {model}" in json.loads(started.read_text())["trained"]["command"]


def test_a_student_refuses_a_model_of_other_inputs_in_one_line(tmp_path: Path) -> None:
    model = _dagger(tmp_path / "model", SMALL.num_envs * SMALL.steps, 0, NOISY, "estimator-uncertainty")
    with pytest.raises(ValueError, match="takes --inputs estimator-uncertainty, not navigator-features"):
        imitate(tmp_path / "other", Recipe(seed=1, nav=NOISY, inputs="navigator-features", imitation=SMALL,
                                           init=str(model)))


def test_the_memoryless_student_learns_and_loads_as_a_ppo_navigator(tmp_path: Path) -> None:
    from geomagnav.agents.loading import load_learned_navigator

    rx, ry, rs, _ = collect(NOISY, "estimator-uncertainty", SMALL, seed=1, student=None)
    test = collect(NOISY, "estimator-uncertainty", SMALL, seed=2, student=None)
    torch.manual_seed(0)
    student = MLPStudent(rx.shape[2], PPOConfig(), SMALL)
    student.obs_rms.update(rx.reshape(-1, rx.shape[2]).astype(np.float64))
    before = _mse(student.agent, *test[:3])
    data = episodes(rx, ry, rs)
    student.fit(data, 6 * len(data), np.random.default_rng(0))
    after = _mse(student.agent, *test[:3])
    assert after < 0.7 * before
    card = _dagger(tmp_path, 2 * SMALL.num_envs * SMALL.steps, 0, NOISY, "estimator-uncertainty", icfg=SMALL,
                   algorithm="ppo")
    assert card.name == "ppo.json" and json.loads(card.read_text())["trained"]["command"].startswith(
        "geomagnav train --algo ppo --teacher filter-oracle")
    assert load_learned_navigator("ppo", card).inputs == "estimator-uncertainty"
    student.save(tmp_path / "fitted.safetensors")  # the saved file acts as the fitted student
    loaded = SB3PPOPolicy.load(tmp_path / "fitted.safetensors")
    # the same weights at other addresses may take another BLAS kernel: ~10 float32 units of an action in [-1, 1]
    np.testing.assert_allclose(loaded.predict(test[0][5])[0], student.agent.predict(test[0][5])[0], rtol=0, atol=1e-6)


def test_reproduce_retrains_an_imitation_card_to_the_same_weights(tmp_path: Path) -> None:
    from geomagnav.paper.reproduce import retrain_card

    card = _dagger(tmp_path / "run", SMALL.num_envs * SMALL.steps, 3, NOISY, "estimator-uncertainty", icfg=SMALL)
    again = retrain_card(card, tmp_path / "train", progress=False)
    a = PPOLSTMAgent.load(card.parent / "ppo-lstm.safetensors").policy.state_dict()
    b = PPOLSTMAgent.load(again.parent / "ppo-lstm.safetensors").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


def _ship(card: Path, shipped: Path, name: str, **changes: Any) -> Path:
    """``card`` and its weights copied into ``shipped`` as model NAME (as src/geomagnav/models holds them)."""
    record = json.loads(card.read_text())
    (shipped / f"{name}.safetensors").write_bytes((card.parent / record["weights"]).read_bytes())
    record["weights"] = f"{name}.safetensors"
    record["recipe"].update(changes)  # keys of its recipe, e.g. the model it starts from
    (shipped / f"{name}.json").write_text(json.dumps(record))
    return shipped / f"{name}.json"


def test_reproduce_retrains_a_ppo_stage_from_nothing_its_initial_model_first(tmp_path: Path,
                                                                             monkeypatch: pytest.MonkeyPatch) -> None:
    """A card of ``train --init NAME`` (a DAgger student's PPO stage): full mode retrains NAME from its
    own card, then the stage from the retrained NAME, and lands on the shipped weights."""
    from geomagnav.experiments.train import train_ppo_lstm
    from geomagnav.paper import reproduce

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    student = _ship(_dagger(tmp_path / "student", SMALL.num_envs * SMALL.steps, 3, NOISY, "estimator-uncertainty",
                            icfg=SMALL), shipped, "tiny-student")
    monkeypatch.setattr(reproduce, "shipped_model",
                        lambda name: shipped / f"{name}.json" if (shipped / f"{name}.json").exists() else None)
    config = tmp_path / "stage.yaml"
    PPOLSTMConfig(num_envs=4, n_steps=32, batch_size=32, n_epochs=1, actor_warmup_updates=1).to_yaml(config)
    stage = train_ppo_lstm(tmp_path / "stage", Recipe(timesteps=256, nav=NOISY, inputs="estimator-uncertainty",
                                                      init=str(student), config_file=str(config)), progress=False)
    again = reproduce.retrain_card(_ship(stage, shipped, "tiny-stage", init="tiny-student"), tmp_path / "train",
                                   progress=False)
    first = tmp_path / "train" / "tiny-student" / "ppo-lstm.json"
    assert first.exists() and json.loads(again.read_text())["recipe"]["init"] == str(first)
    a = PPOLSTMAgent.load(stage.parent / "ppo-lstm.safetensors").policy.state_dict()
    b = PPOLSTMAgent.load(again.parent / "ppo-lstm.safetensors").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(("option", "changed"), [
    ("--teacher-margin", {"icfg": dataclasses.replace(SMALL, teacher_margin=2.0)}),
    ("--noise", {"nav": NavConfig()}),
    ("--seed", {"seed": 1}),
])
def test_resume_with_other_options_is_refused(tmp_path: Path, option: str, changed: dict[str, Any]) -> None:
    run: dict[str, Any] = {"nav": NOISY, "seed": 0, "icfg": SMALL}
    steps = SMALL.num_envs * SMALL.steps
    _dagger(tmp_path, steps, inputs="estimator-uncertainty", **run)  # round 0
    before = (tmp_path / "imitation.pt").read_bytes()
    with pytest.raises(ValueError, match=f"started with {option} "):
        _dagger(tmp_path, 2 * steps, inputs="estimator-uncertainty", resume=True, **{**run, **changed})
    assert (tmp_path / "imitation.pt").read_bytes() == before
    _dagger(tmp_path, 2 * steps, inputs="estimator-uncertainty", resume=True, **run)  # the budget may grow
    with pytest.raises(ValueError, match="fewer than the 2"):  # not shrink
        _dagger(tmp_path, steps, inputs="estimator-uncertainty", resume=True, **run)


STRAPDOWN = NavConfig(sensor="strapdown")
LED = dataclasses.replace(SMALL, teacher="kalman", lead="ppo-lstm-strapdown-noise", num_envs=6, steps=40)


def test_a_lead_flies_each_episode_until_its_pairs_gate_hands_over() -> None:
    """With ``lead`` the teacher's round is flown as by a noise-gated pair led by the lead with the teacher
    as its quiet member: the lead until the pair's gate hands the vehicle over (at step 4, whatever the
    track's shape), the teacher after (told the lead's moves: it dead-reckons); the labels are the moves
    flown."""
    from geomagnav.agents.classical.kalman import Kalman
    from geomagnav.agents.gated import UNDECIDED, NoiseGatedNavigator
    from geomagnav.agents.loading import load_learned_navigator
    from geomagnav.experiments.imitate import lead_navigator

    nav = STRAPDOWN.replace(max_steps=12)  # short episodes: every vehicle begins several
    icfg = dataclasses.replace(LED, num_envs=24)
    _, y, starts, _ = collect(nav, "strapdown-world", icfg, seed=4, student=None)
    _, alone, _, _ = collect(nav, "strapdown-world", dataclasses.replace(icfg, lead=""), seed=4, student=None)
    env = training_env(icfg.num_envs, nav, "strapdown-world")
    env.reset(seed=4)
    pair = NoiseGatedNavigator("pair", load_learned_navigator("ppo-lstm", "ppo-lstm-strapdown-dagger"),
                               lead_navigator(icfg.lead, nav), lead="noisy")
    teacher, p_state, t_state = Kalman(), None, None
    start, led_steps = np.ones(icfg.num_envs, bool), []
    for t in range(icfg.steps):
        by_pair, p_state = pair.predict(env.env.obs.copy(), p_state, start.copy())
        own, t_state = teacher.predict(env.env.obs.copy(), t_state, start.copy())
        leading = p_state.choice == UNDECIDED  # the pair's lead still steers
        action = np.where(leading[:, None], by_pair, own)
        t_state = teacher.taken(t_state, action)
        np.testing.assert_allclose(y[t], action, rtol=0, atol=1e-5)  # the pair's members run on fewer rows
        led_steps.append(p_state.steps[leading] - 1)
        _, _, terminated, truncated, _ = env.step(action)
        start = np.asarray(terminated | truncated, bool)
    assert starts[1:].sum() >= icfg.num_envs  # later episodes were led too
    led = np.concatenate(led_steps)
    assert led.max() == icfg.lead_steps - 1  # the lead flew steps 0-3 of each, none beyond
    assert not np.allclose(y[:icfg.lead_steps], alone[:icfg.lead_steps])  # kalman alone begins with its probe


def test_a_lead_is_recorded_and_refused_for_another_sensor(tmp_path: Path) -> None:
    card = _dagger(tmp_path, LED.num_envs * LED.steps, 0, STRAPDOWN, "strapdown-world", icfg=LED)
    record = json.loads(card.read_text())
    imitation, command = record["recipe"]["imitation"], record["trained"]["command"]
    assert imitation["lead"] == "ppo-lstm-strapdown-noise" and imitation["lead_steps"] == 4
    assert "--teacher kalman" in command and "--lead ppo-lstm-strapdown-noise --lead-steps 4" in command
    plain = _dagger(tmp_path / "plain", SMALL.num_envs * SMALL.steps, 0, NOISY, "estimator-uncertainty", icfg=SMALL)
    assert json.loads(plain.read_text())["recipe"]["imitation"]["lead"] == ""  # none
    with pytest.raises(ValueError, match="trained with the strapdown sensor, not ned"):
        _dagger(tmp_path / "ned", SMALL.num_envs * SMALL.steps, 0, NavConfig(), "ned-world",
                icfg=dataclasses.replace(SMALL, lead="ppo-lstm-strapdown-noise"))
    with pytest.raises(ValueError, match="a lead is one learned model"):  # not a pair
        _dagger(tmp_path / "pair", LED.num_envs * LED.steps, 0, STRAPDOWN, "strapdown-world",
                icfg=dataclasses.replace(LED, lead="ppo-lstm-strapdown"))
    with pytest.raises(ValueError, match="lead_steps must be at least 4"):
        dataclasses.replace(LED, lead_steps=3)


def test_reproduce_retrains_a_led_student_its_lead_first(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A card of ``train --teacher T --lead NAME``: full mode retrains NAME from its card, then the student
    led by the retrained NAME, and lands on the same weights."""
    from geomagnav.agents import loading
    from geomagnav.paper import reproduce

    shipped = tmp_path / "shipped"
    shipped.mkdir()
    small = dataclasses.replace(LED, lead="")
    lead = _ship(_dagger(tmp_path / "lead", small.num_envs * small.steps, 3, STRAPDOWN, "strapdown-world", icfg=small),
                 shipped, "tiny-lead")
    for module in (loading, reproduce):
        monkeypatch.setattr(module, "shipped_model",
                            lambda name: shipped / f"{name}.json" if (shipped / f"{name}.json").exists() else None)
    led = _dagger(tmp_path / "led", LED.num_envs * LED.steps, 3, STRAPDOWN, "strapdown-world",
                  icfg=dataclasses.replace(LED, lead="tiny-lead"))
    again = reproduce.retrain_card(_ship(led, shipped, "tiny-led"), tmp_path / "train", progress=False)
    first = tmp_path / "train" / "tiny-lead" / "ppo-lstm.json"
    assert lead.exists() and first.exists()
    assert json.loads(again.read_text())["recipe"]["imitation"]["lead"] == str(first)
    a = PPOLSTMAgent.load(led.parent / "ppo-lstm.safetensors").policy.state_dict()
    b = PPOLSTMAgent.load(again.parent / "ppo-lstm.safetensors").policy.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in a)


class _Outcomes:
    """An episode log that keeps each finished episode's success."""

    def __init__(self) -> None:
        self.success: list[bool] = []

    def episode(self, timestep: int, env: int, success: bool, ret: float, length: int) -> None:
        self.success.append(success)


def test_the_map_oracle_teaches_the_way_through_a_strong_crust() -> None:
    """On the Kursk anomaly under WMMHR (~400 nT of crust) the map-oracle teacher's own round reaches its targets;
    the filter-oracle's local gradient leads into the crust's local minima on the same tasks."""
    from geomagnav.field import GridSpec, Region

    nav = NavConfig(grid=GridSpec(region=Region(46.0, 56.0, 32.0, 42.0), field="wmmhr"))
    share = {}
    for teacher in ("map-oracle", "filter-oracle"):
        log = _Outcomes()
        collect(nav, "estimator-uncertainty", dataclasses.replace(SMALL, steps=400, teacher=teacher), seed=3,
                student=None, log=log)
        assert len(log.success) >= 16  # most vehicles finished an episode or more
        share[teacher] = float(np.mean(log.success))
    assert share["map-oracle"] >= 0.9, share
    assert share["map-oracle"] >= share["filter-oracle"] + 0.15, share
