"""The candidates of issue 18 for the PPO-LSTM update and the DAgger student, measured side by side.

Run one at a time (prints one JSON line; the machine is shared, so every comparison is interleaved in
one process and medians are reported):

    .venv/bin/python benchmarks/update_candidates.py kernel    # LSTM forward + backward: numba vs oneDNN
    .venv/bin/python benchmarks/update_candidates.py update    # one update: fused numba vs oneDNN, and the GEMM floor
    .venv/bin/python benchmarks/update_candidates.py compile   # torch.compile of the heads, of the whole minibatch
    .venv/bin/python benchmarks/update_candidates.py threads   # the critic half of the fused minibatch on a thread
    .venv/bin/python benchmarks/update_candidates.py teacher   # DAgger: the teacher's labels on a thread

docs/trainer.md ("The update at this size") has the figures.
"""

from __future__ import annotations

import argparse
import json
import statistics
import threading
import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import torch
from torch.nn.utils.rnn import pack_padded_sequence

from geomagnav.agents.ppo_lstm import PPOLSTMConfig, PPOLSTMTrainer, build_sequences
from geomagnav.agents.ppo_lstm import fused as F
from geomagnav.agents.ppo_lstm.lstm_kernel import blas, lstm_packed
from geomagnav.envs import NavCore
from geomagnav.field import FieldGrid
from geomagnav.inputs.env import InputEnv

#: An update's arithmetic (docs/trainer.md: ~106 kFLOP a sample forward, × 3, × 20 epochs × 2048).
UPDATE_GFLOP = 13.1


def interleaved(runs: dict[str, Callable[[], object]], repeats: int, inner: int = 1) -> dict[str, list[float]]:
    """Seconds per call of each run, ``repeats`` rounds in alternating order, ``inner`` calls a round."""
    for fn in runs.values():
        fn()
    out: dict[str, list[float]] = {k: [] for k in runs}
    for r in range(repeats):
        for k in runs if r % 2 == 0 else list(runs)[::-1]:
            t = time.perf_counter()
            for _ in range(inner):
                runs[k]()
            out[k].append((time.perf_counter() - t) / inner)
    return out


def summary(times: dict[str, list[float]], unit: float = 1e3) -> dict[str, dict[str, float]]:
    return {k: {"median": statistics.median(v) * unit, "min": min(v) * unit} for k, v in times.items()}


def trainer(kernel: str, steps: int = 4096) -> PPOLSTMTrainer:
    """The bench's trainer (32 envs, navigator features, Table 1) after ``steps`` and one more rollout."""
    cfg = PPOLSTMConfig(seed=0, lstm_kernel=kernel)
    tr = PPOLSTMTrainer(InputEnv(NavCore(cfg.num_envs, grid=FieldGrid.load()), "navigator-features"), cfg)
    tr.train(steps)
    tr.rollout.collect(None)
    return tr


def bench_kernel() -> dict[str, Any]:
    """One LSTM(14 → 64) forward + backward: oneDNN on right-padded sequences against the numba kernel
    on the same sequences packed, at the PPO minibatch's and the DAgger batch's shapes (ms)."""
    g = torch.Generator().manual_seed(0)
    cases = {"ppo 64 steps x 8": [64] * 8, "ppo 12 cut sequences": [64, 64, 64, 64, 64, 60, 40, 33, 20, 17, 15, 11],
             "dagger 64 episodes": (torch.rand(64, generator=g) ** 2 * 400).long().clamp(10, 400).tolist()}
    cases["dagger 64 episodes"][0] = 400
    out: dict[str, Any] = {}
    for name, lens in cases.items():
        lengths = torch.tensor(sorted(lens, reverse=True))
        n_t, n_b = int(lengths[0]), len(lens)
        module = torch.nn.LSTM(14, 64)
        x = torch.randn(n_t, n_b, 14, generator=g)
        state = (torch.zeros(1, n_b, 64), torch.zeros(1, n_b, 64))
        packed = pack_padded_sequence(x, lengths)

        def padded(module: torch.nn.LSTM = module, x: torch.Tensor = x, state: Any = state) -> None:
            module(x, state)[0].sum().backward()

        def numba(module: torch.nn.LSTM = module, packed: Any = packed, state: Any = state) -> None:
            lstm_packed(module, packed.data, packed.batch_sizes, state)[0].sum().backward()

        big = n_t > 100
        times = interleaved({"onednn_padded": padded, "numba_packed": numba}, 7 if big else 30, 1 if big else 4)
        out[name] = {"steps": n_t, "sequences": n_b, "real_steps": int(lengths.sum()), **summary(times)}
    return out


def bench_update() -> dict[str, Any]:
    """One update (20 epochs of the same rollout) with each kernel, and a 512³ GEMM: the floor."""
    trs = {k: trainer(k) for k in ("numba", "onednn")}
    a, b = torch.randn(512, 512), torch.randn(512, 512)

    def gemm() -> None:
        for _ in range(20):
            torch.mm(a, b)

    runs: dict[str, Callable[[], object]] = {k: (lambda tr=tr: tr.update.run(tr.rollout.buffer, 1.0))
                                             for k, tr in trs.items()}
    times = interleaved({**runs, "gemm": gemm}, 7)
    gflops = 20 * 2 * 512**3 / statistics.median(times["gemm"]) / 1e9
    floor_ms = UPDATE_GFLOP / gflops * 1e3
    out: dict[str, Any] = {"gemm_512_gflops": gflops, "floor_ms": floor_ms}
    for k in trs:
        ms = statistics.median(times[k]) * 1e3
        out[k] = {"update_ms": ms, "update_ms_min": min(times[k]) * 1e3, "gflops": UPDATE_GFLOP / ms * 1e3,
                  "share_of_floor": floor_ms / ms}
    return out


def minibatch_args(tr: PPOLSTMTrainer) -> tuple[Any, ...]:
    buf, cfg = tr.rollout.buffer, tr.config
    mb = tr.update.minibatches(*build_sequences(buf.episode_start, cfg.bptt_len))[0]
    return mb, buf


def bench_compile() -> dict[str, Any]:
    """torch.compile (inductor, g++) of the heads and losses, and of the whole oneDNN minibatch (ms)."""
    tr = trainer("onednn")
    pol, cfg, n = tr.policy, tr.config, tr.config.n_steps
    mb, buf = minibatch_args(tr)
    flat, valid, flat0, vflat = mb
    st = buf.stored_states(flat0)
    pos = valid.reshape(-1).nonzero().squeeze(1)
    tail = (buf.actions.reshape(n, -1)[vflat], buf.log_probs.reshape(n)[vflat], buf.advantages.reshape(n)[vflat],
            buf.returns.reshape(n)[vflat])

    def losses(mean: torch.Tensor, values: torch.Tensor, act: torch.Tensor, old: torch.Tensor, adv: torch.Tensor,
               ret: torch.Tensor) -> torch.Tensor:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        log_ratio = pol.log_prob(mean, act) - old
        ratio = torch.exp(log_ratio)
        pg = -torch.min(adv * ratio, adv * torch.clamp(ratio, 1 - cfg.clip_range, 1 + cfg.clip_range)).mean()
        return pg - cfg.ent_coef * pol.entropy() + cfg.vf_coef * (ret - values).square().mean()

    def heads(lp: torch.Tensor, lv: torch.Tensor, *tail: torch.Tensor) -> torch.Tensor:
        return losses(pol.action_net(pol.policy_net(lp)), pol._value_from_latent(lv), *tail)

    def whole(obs: torch.Tensor, *tail: torch.Tensor) -> torch.Tensor:
        rows = obs.shape[0] * obs.shape[1]
        lp = pol.lstm_actor(obs, st.pi)[0].reshape(rows, -1).index_select(0, pos)
        assert pol.lstm_critic is not None and st.vf is not None
        lv = pol.lstm_critic(obs, st.vf)[0].reshape(rows, -1).index_select(0, pos)
        return heads(lp, lv, *tail)

    latents = (torch.randn(len(vflat), 64, requires_grad=True), torch.randn(len(vflat), 64, requires_grad=True))
    obs = buf.obs.reshape(n, -1)[flat]
    out: dict[str, Any] = {}
    for name, fn, args in (("heads", heads, (*latents, *tail)), ("whole_minibatch", whole, (obs, *tail))):
        t = time.perf_counter()
        compiled = torch.compile(fn)
        compiled(*args).backward()
        compile_s = time.perf_counter() - t
        times = interleaved({"eager": lambda fn=fn, args=args: fn(*args).backward(),
                             "compiled": lambda c=compiled, args=args: c(*args).backward()}, 11, 20)
        out[name] = {"compile_s": compile_s, **summary(times)}
    return out


def bench_threads() -> dict[str, Any]:
    """The fused minibatch's actor half here and its critic half on a persistent worker thread (both
    nogil numba), against both halves in turn (ms a minibatch)."""
    tr = trainer("numba")
    mb, buf = minibatch_args(tr)
    n, v = tr.config.n_steps, mb[3]
    fz = tr.update.fused
    assert fz is not None
    fz.bind()
    st = buf.stored_states(mb[2])
    assert st.vf is not None

    def col(t: torch.Tensor) -> np.ndarray:
        return t.reshape(n, -1)[v].contiguous().numpy()

    x, act = col(buf.obs), col(buf.actions)
    lp, adv, ret, old_v = (col(t)[:, 0].copy() for t in (buf.log_probs, buf.advantages, buf.returns, buf.values))
    bs = mb[1].sum(1).numpy()
    p, g, gemm, stats = fz.params, fz.grads, blas()[0], np.zeros(5, np.float32)
    h_pi, c_pi, h_vf, c_vf = st.pi[0][0].numpy(), st.pi[1][0].numpy(), st.vf[0][0].numpy(), st.vf[1][0].numpy()

    def actor() -> None:
        F.actor_half(gemm, x, bs, h_pi, c_pi, act, lp, adv, p[0], p[2], p[3], p[6], g[0], g[2], g[3], g[6],
                     fz.coef, fz.relu, stats)

    def critic() -> None:
        F.critic_half(gemm, x, bs, h_vf, c_vf, ret, old_v, p[1], p[4], p[5], g[1], g[4], g[5], fz.coef, fz.relu,
                      stats)

    go, done = threading.Event(), threading.Event()

    def worker() -> None:
        while True:
            go.wait()
            go.clear()
            critic()
            done.set()

    threading.Thread(target=worker, daemon=True).start()

    def two_threads() -> None:
        go.set()
        actor()
        done.wait()
        done.clear()

    return summary(interleaved({"serial": lambda: (actor(), critic()), "two_threads": two_threads}, 21, 20))


def bench_teacher() -> dict[str, Any]:
    """DAgger flight of the shipped strapdown student's recipe (512 vehicles): the teacher's labels on a
    thread while the student acts, against one after the other (ms a step, 300 steps a run)."""
    from geomagnav.agents.card_schema import migrate
    from geomagnav.agents.loading import shipped_model
    from geomagnav.experiments.bench import DAGGER_CARD
    from geomagnav.experiments.imitate import TEACHERS, LSTMStudent
    from geomagnav.experiments.recipe import Recipe
    from geomagnav.experiments.train import training_env

    path = shipped_model(DAGGER_CARD)
    assert path is not None
    recipe = Recipe.from_card(migrate(json.loads(path.read_text()), path))
    icfg = recipe.imitation
    assert icfg is not None
    env = training_env(icfg.num_envs, recipe.nav, recipe.inputs)
    core = env.env
    student = LSTMStudent(env.obs_dim, PPOLSTMConfig(), icfg).agent
    teacher = TEACHERS[icfg.teacher](margin=icfg.teacher_margin, forgetting=icfg.teacher_forgetting,
                                     linearization=icfg.teacher_linearization, weave_deg=icfg.teacher_weave_deg)
    teacher.bind(core)
    pool = ThreadPoolExecutor(1)

    def flight(threaded: bool) -> None:
        x, start, t_state, s_state = env.reset(seed=1), np.ones(icfg.num_envs, bool), None, None
        for _ in range(300):
            if threaded:
                label = pool.submit(teacher.predict, core.obs.copy(), t_state, start.copy())
                action, s_state = student.predict(x, s_state, start.copy(), deterministic=True)
                _, t_state = label.result()
            else:
                _, t_state = teacher.predict(core.obs.copy(), t_state, start.copy())
                action, s_state = student.predict(x, s_state, start.copy(), deterministic=True)
            x, _, terminated, truncated, _ = env.step(action)
            start = np.asarray(terminated | truncated, bool)

    times = interleaved({"serial": lambda: flight(False), "teacher_thread": lambda: flight(True)}, 4)
    return summary(times, unit=1e3 / 300)


BENCHES = {"kernel": bench_kernel, "update": bench_update, "compile": bench_compile, "threads": bench_threads,
           "teacher": bench_teacher}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("which", choices=tuple(BENCHES))
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(json.dumps({args.which: BENCHES[args.which]()}))


if __name__ == "__main__":
    main()
