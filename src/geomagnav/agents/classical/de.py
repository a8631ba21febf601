"""DE: differential-evolution search over headings (after Zhou et al.), every evaluation a real move.

The population is NP headings x_1..x_NP (radians, in the vehicle's own dead-reckoning frame,
whose zero is the unknown initial heading). Fitness of a heading is the progress that a real
move along it achieved: the drop of the normalized geomagnetic distance per km,

    f(u) = (d_before − d_after) / L,   d = ‖(B_t − B_meas) / D‖  (paper eq. 6, D from the first
    measurement with the same floor as the env),

(under the strapdown sensor, ``DE(sensor="strapdown")``, d of the magnetic-frame components
(H, 0, Z) and (H_t, 0, Z_t), :func:`geomagnav.envs.sensor.magnetic_frame`: the body-frame reading
turns with the vehicle, H and Z do not; under ``heading-ref`` with an error, d in the target's frame with the
across component weighed by the reference's stated error, :mod:`geomagnav.agents.classical.heading_error`),
so each fitness evaluation costs one step and its path
length, as the paper's critique of heuristic search says. Generation loop, one trial per decision:

1. the individual i to challenge cycles through the population;
2. mutation, DE/rand/1 with wrapped angles: v = x_r1 + F · wrap(x_r2 − x_r3), r1, r2, r3 ≠ i
   distinct, plus a Gaussian dither of ``jitter_deg``; crossover is trivial in one dimension (the
   mutant always carries the forced gene);
3. the vehicle moves along u = wrap(v) and measures: f(u) from its measurements;
4. greedy selection: x_i ← u if f(u) ≥ f_i;
5. after NP trials, ``exploit_steps`` moves along the fittest heading, each re-measuring its
   fitness (the vehicle has to get somewhere between searches).

Because the vehicle moves, old fitness values go stale; each generation they decay by
``fitness_decay`` so that recent evidence wins. The first generation evaluates the initial
population (NP headings evenly spread, randomly rotated).

| parameter | default | meaning |
|---|---|---|
| population | 6 | NP |
| f | 0.5 | differential weight F |
| exploit_steps | 6 | moves along the best heading per generation |
| jitter_deg | 40 | dither added to each mutant |
| fitness_decay | 0.7 | per generation |
| step_km | 4.0 | probe step; ``near_step_km`` (3.0) once d < 0.1 |
| denominator_floor_nT | 100 | as the env's |
| seed | 0 | with each vehicle's start, keys its own generator (mutation indices, initial rotation) |
| heading_error_deg | None | the heading reference's stated 1σ offset (degrees); None: the bound env's |
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from geomagnav.agents.base import Navigator, as_batch, heading_to_action, start_batch
from geomagnav.agents.classical.heading_error import ReferencedReading
from geomagnav.envs.core import NavCore
from geomagnav.envs.episode_draws import keyed_generator
from geomagnav.envs.guidance import wrap_angles as wrap
from geomagnav.envs.sensor import SensorName, get_sensor, magnetic_frame


@dataclass
class DEState:
    """Per-vehicle memory of :class:`DE` (N rows)."""

    heading: np.ndarray  # (N,) own-frame heading, rad
    population: np.ndarray  # (N, NP) headings, rad
    fitness: np.ndarray  # (N, NP) progress per km (−inf: not evaluated)
    member: np.ndarray  # (N,) member challenged (trial phase) or flown (exploit phase)
    phase: np.ndarray  # (N,) position in the generation: < NP trial moves, then exploit moves
    trial: np.ndarray  # (N,) heading of the pending trial
    pending: np.ndarray  # (N,) bool: a trial move awaits its measurement
    d_before: np.ndarray  # (N,) normalized distance before the pending move
    step: np.ndarray  # (N,) length of the pending move, km
    evaluations: np.ndarray  # (N,) trials so far this episode
    inv_d: np.ndarray  # (N, 3)
    streams: list[np.random.Generator]  # (N,) each vehicle's own: its search is the same in any batch

    @classmethod
    def empty(cls, n: int, pop: int) -> DEState:
        ints = lambda: np.zeros(n, dtype=np.int64)  # noqa: E731
        return cls(heading=np.zeros(n), population=np.zeros((n, pop)), fitness=np.full((n, pop), -np.inf),
                   member=ints(), phase=ints(), trial=np.zeros(n), pending=np.zeros(n, dtype=bool),
                   d_before=np.zeros(n), step=np.zeros(n), evaluations=ints(), inv_d=np.ones((n, 3)),
                   streams=[np.random.default_rng(0)] * n)  # each replaced at its row's reset


class DE(ReferencedReading, Navigator):
    """Differential-evolution heading search (see the module docstring)."""

    name = "de"

    def __init__(self, population: int = 6, f: float = 0.5, exploit_steps: int = 6, fitness_decay: float = 0.7,
                 step_km: float = 4.0, near_step_km: float = 3.0, denominator_floor_nT: float = 100.0,
                 jitter_deg: float = 40.0, seed: int = 0, sensor: SensorName = "ned",
                 heading_error_deg: float | None = None) -> None:
        self.sensor = get_sensor(sensor).name
        if population < 4:
            raise ValueError("DE/rand/1 needs a population of at least 4")
        self.pop, self.f, self.exploit, self.decay = population, f, exploit_steps, fitness_decay
        self.step_km, self.near_step_km, self.floor = step_km, near_step_km, denominator_floor_nT
        self.jitter = np.radians(jitter_deg)
        self.seed = seed
        self.heading_error_deg = heading_error_deg

    def bind(self, core: NavCore) -> None:
        super().bind(core)
        self.take_reference(core, self.privileged)

    def _reset_rows(self, s: DEState, obs: np.ndarray, rows: np.ndarray) -> None:
        # Each vehicle's draws from a stream keyed by the seed and what it knows at its start (its first
        # reading and the target's signature), never by its place in the batch.
        for i in rows:
            s.streams[i] = keyed_generator(f"de|{self.seed}|{np.round(obs[i].astype(np.float64), 2).tolist()!r}")
        spread = 2 * np.pi * np.arange(self.pop) / self.pop
        s.population[rows] = wrap(spread[None] + np.array([[s.streams[i].uniform(-np.pi, np.pi)] for i in rows]))
        s.fitness[rows] = -np.inf
        s.heading[rows], s.member[rows], s.phase[rows], s.pending[rows], s.evaluations[rows] = 0.0, 0, 0, False, 0
        inv_d = 1.0 / np.maximum(np.abs(obs[rows, 3:] - obs[rows, :3]), self.floor)
        s.inv_d[rows] = self.weigh_across(obs[rows], inv_d)

    def _mutants(self, s: DEState) -> np.ndarray:
        n, pop = s.population.shape
        # Three distinct indices, all different from the challenged member (rejection per row).
        idx = np.argsort(np.array([g.random(pop) for g in s.streams]), axis=1)
        idx = np.where(idx == s.member[:, None], -1, idx)
        picks = np.array([row[row >= 0][:3] for row in idx])
        rows = np.arange(n)[:, None]
        x1, x2, x3 = (s.population[rows, picks[:, j:j + 1]][:, 0] for j in range(3))
        # Dither keeps a converged population searching: the landscape moves with the vehicle, and
        # a population of equal headings would otherwise breed only copies of itself.
        return wrap(x1 + self.f * wrap(x2 - x3) + self.jitter * np.array([g.standard_normal() for g in s.streams]))

    def predict(self, observation: np.ndarray, state: Any = None, episode_start: np.ndarray | None = None,
                deterministic: bool = True) -> tuple[np.ndarray, DEState]:
        if get_sensor(self.sensor).body_frame:
            observation = magnetic_frame(as_batch(observation, None)[0])
        else:
            observation = self.referenced_frame(observation)
        obs, s = start_batch(observation, state, episode_start, DEState, lambda n: DEState.empty(n, self.pop),
                             self._reset_rows)
        d_now = np.linalg.norm((obs[:, 3:] - obs[:, :3]) * s.inv_d, axis=1)
        n = len(obs)
        all_rows = np.arange(n)
        # Score the move just made: a trial challenges its member (greedy selection); an exploit
        # move re-measures the best heading's fitness.
        rows = np.flatnonzero(s.pending)
        if len(rows):
            fit = (s.d_before[rows] - d_now[rows]) / s.step[rows]
            m = s.member[rows]
            trial_rows = s.phase[rows] < self.pop
            tr, tm, tf = rows[trial_rows], m[trial_rows], fit[trial_rows]
            better = tf >= s.fitness[tr, tm]
            s.population[tr[better], tm[better]] = s.trial[tr[better]]
            s.fitness[tr[better], tm[better]] = tf[better]
            er, em = rows[~trial_rows], m[~trial_rows]
            s.fitness[er, em] = fit[~trial_rows]
            s.phase[rows] = (s.phase[rows] + 1) % (self.pop + self.exploit)
            new_generation = rows[s.phase[rows] == 0]
            s.fitness[new_generation] *= np.where(np.isfinite(s.fitness[new_generation]), self.decay, 1.0)
        # Next move: trial phase challenges member `phase` (first generation: the member itself, later a
        # DE/rand/1 mutant); exploit phase flies the best heading.
        trial_phase = s.phase < self.pop
        s.member = np.where(trial_phase, s.phase, np.argmax(s.fitness, axis=1))
        first = s.evaluations < self.pop
        mutants = self._mutants(s)
        trial = np.where(trial_phase & ~first, mutants, s.population[all_rows, s.member])
        step = np.where(d_now < 0.1, self.near_step_km, self.step_km)
        turn = wrap(trial - s.heading)
        s.heading = wrap(s.heading + turn)
        s.trial, s.pending, s.d_before, s.step = trial, np.ones(n, dtype=bool), d_now, step
        s.evaluations += 1
        return heading_to_action(turn, step), s
