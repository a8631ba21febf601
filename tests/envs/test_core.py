"""The batched core: semantics by hand, determinism, the three views, bad input."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

import geomagnav  # noqa: F401 - registers GeoMagNav-v0
from geomagnav.envs import NavConfig, NavCore, Task, parse_noise
from geomagnav.envs.guidance import mpsc_heading
from geomagnav.envs.gym_env import GeoMagNavEnv
from geomagnav.envs.vec_env import NavVecEnv
from geomagnav.field import FieldGrid

LUANDA, LOBITO = (-8.8383, 13.2344), (-12.3644, 13.5364)


def _plane(grid: FieldGrid, latlon: tuple[float, float]) -> np.ndarray:
    return np.array(grid.region.to_plane(*latlon), dtype=float)


def test_one_step_by_hand(grid: FieldGrid) -> None:
    """Kinematics, observation, reward and bookkeeping of one step, recomputed from the grid."""
    cfg = NavConfig()
    core = NavCore(1, cfg, grid, autoreset=False)
    start, target = _plane(grid, LUANDA), _plane(grid, LOBITO)
    core.reset(seed=3, starts=start[None], targets=target[None])
    phi0 = float(core.heading[0])
    action = np.array([[0.25, -0.5]])
    obs, reward, terminated, truncated, _ = core.step(action)

    phi = (phi0 + math.pi * 0.25 + math.pi) % (2 * math.pi) - math.pi
    length = 4.0 - 0.5
    pos = start + length * np.array([math.cos(phi), math.sin(phi)])
    # the core's compiled step against this NumPy formula: a float64 unit of a ~9000 km northing is 2e-12 km,
    # so 1e-9 km (1 µm) leaves room for a few units; a wrong step is metres off
    np.testing.assert_allclose(core.pos[0], pos, rtol=0, atol=1e-9)
    assert core.heading[0] == pytest.approx(phi) and core.path[0] == pytest.approx(length)  # approx's 1e-6

    b_t, b_0, b = grid.value(*target), grid.value(*start), grid.value(*pos)
    np.testing.assert_allclose(obs[0], np.concatenate([b, b_t]).astype(np.float32))  # no noise configured
    denom = np.maximum(np.abs(b_t - b_0), cfg.denominator_floor_nT)
    d0, d1 = np.linalg.norm((b_t - b_0) / denom), np.linalg.norm((b_t - b) / denom)
    phi_star = mpsc_heading(grid.gradient(*pos), b_t - b, 1 / denom)
    delta = (phi - phi_star + math.pi) % (2 * math.pi) - math.pi
    expected = cfg.alpha * (d0 - d1) + cfg.beta * (math.pi / 4 - abs(delta))
    assert reward[0] == pytest.approx(expected, rel=1e-5)  # the core's reward is float32
    assert not terminated[0] and not truncated[0]


def test_mpsc_heading_points_at_the_target_in_a_linear_field() -> None:
    g = np.array([[7.5, 1.0], [1.0, 0.7], [4.3, 0.6]])
    dp = np.array([-120.0, 35.0])  # the target is 120 km south, 35 km east
    heading = mpsc_heading(g, g @ dp, np.array([1 / 900, 1 / 150, 1 / 500]))
    assert heading == pytest.approx(math.atan2(dp[1], dp[0]), abs=1e-9)


def test_oracle_straight_flight_reaches_the_target_and_succeeds(grid: FieldGrid) -> None:
    core = NavCore(1, NavConfig(), grid, autoreset=False)
    start, target = _plane(grid, LUANDA), _plane(grid, LOBITO)
    core.reset(seed=0, starts=start[None], targets=target[None])
    for _ in range(200):
        d = core.target[0] - core.pos[0]
        turn = (math.atan2(d[1], d[0]) - core.heading[0] + math.pi) % (2 * math.pi) - math.pi
        _, _, terminated, truncated, info = core.step(np.array([[turn / math.pi, 0.0]]))
        if terminated[0] or truncated[0]:
            break
    assert info["success"][0] and terminated[0]
    straight = np.linalg.norm(target - start)
    assert info["final_distance_km"][0] < max(10.0, 0.05 * straight)  # a true success, not a false one
    assert core.steps[0] < 110  # ~395 km at 4 km a step


def test_leaving_the_area_terminates_as_failure(grid: FieldGrid) -> None:
    core = NavCore(1, NavConfig(turn_mode="absolute"), grid, autoreset=False)
    start, target = _plane(grid, (-5.3, 15.0)), _plane(grid, (-9.0, 15.0))
    core.reset(seed=0, starts=start[None], targets=target[None])
    steps = 0
    for _ in range(10):  # due north (absolute heading 0) leaves the box 0.3° = ~33 km away
        _, _, terminated, _, info = core.step(np.array([[0.0, 1.0]]))
        steps += 1
        if terminated[0]:
            break
    assert terminated[0] and not info["success"][0] and steps == 7
    assert not core.active[0]


def test_truncation_at_the_step_budget(grid: FieldGrid) -> None:
    core = NavCore(1, NavConfig(max_steps=5), grid, autoreset=False)
    core.reset(seed=0, starts=_plane(grid, LUANDA)[None], targets=_plane(grid, LOBITO)[None])
    for _ in range(5):  # circle in place: turn 90° and step 3 km
        _, _, terminated, truncated, _ = core.step(np.array([[0.5, -1.0]]))
    assert truncated[0] and not terminated[0]


def test_autoreset_keeps_the_final_observation(grid: FieldGrid) -> None:
    core = NavCore(4, NavConfig(max_steps=3), grid, autoreset=True)
    core.reset(seed=1)
    for _ in range(3):
        obs, _, _, truncated, info = core.step(np.zeros((4, 2)))
    assert truncated.all() and (info["episode_length"] == 3).all()
    assert not np.array_equal(info["final_obs"][:, 3:], obs[:, 3:])  # new targets after the reset
    assert (core.steps == 0).all()


def test_same_seed_same_trajectories_across_core_single_env_and_vec_env(grid: FieldGrid) -> None:
    cfg = NavConfig(noise=parse_noise(100))
    actions = np.random.default_rng(5).uniform(-0.4, 0.4, (60, 2))

    def run_core() -> np.ndarray:
        core = NavCore(1, cfg, grid)
        out = [core.reset(seed=11)[0]]
        out += [core.step(a[None])[0][0] for a in actions]
        return np.array(out)

    def run_env() -> np.ndarray:
        env = GeoMagNavEnv(cfg, grid)
        out = [env.reset(seed=11)[0]]
        for a in actions:
            obs, _, terminated, truncated, _ = env.step(a)
            out.append(env.reset()[0] if terminated or truncated else obs)
        return np.array(out)

    def run_vec() -> np.ndarray:
        venv = NavVecEnv(1, cfg, grid)
        venv.seed(11)
        out = [venv.reset()[0]]
        out += [venv.step(a[None])[0][0] for a in actions]
        return np.array(out)

    a, b, c = run_core(), run_env(), run_vec()
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)
    np.testing.assert_array_equal(a, run_core())
    assert not np.array_equal(a, NavCore(1, cfg, grid).reset(seed=12)[None][0])


def test_noise_statistics_match_the_model(grid: FieldGrid) -> None:
    cfg = NavConfig(noise=parse_noise("rm3100"))
    core = NavCore(4000, cfg, grid, autoreset=False)
    obs = core.reset(seed=0)
    truth = grid.values(core.pos[:, 0], core.pos[:, 1])
    err = obs[:, :3] - truth
    np.testing.assert_allclose(err.std(axis=0), [44.3, 62.8, 117.2], rtol=0.05)
    np.testing.assert_allclose(obs[:, 3:], core.bt.astype(np.float32))  # the signature is exact


def test_observation_is_exactly_the_documented_vector(grid: FieldGrid) -> None:
    env = GeoMagNavEnv(NavConfig(), grid)
    obs, info = env.reset(seed=0, options={"task": Task(LUANDA, LOBITO)})
    assert obs.shape == (6,) and obs.dtype == np.float32
    n, e = info["position_km"]
    np.testing.assert_allclose(obs[:3], grid.value(n, e), rtol=1e-6)  # float32 obs: 6e-8 a unit
    np.testing.assert_allclose(obs[3:], grid.value(*_plane(grid, LOBITO)), rtol=1e-6)
    assert set(info) == {"position_km", "heading_rad", "distance_km", "steps", "path_km", "success"}


def test_checkers_pass_with_warnings_as_errors(grid: FieldGrid) -> None:
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make("GeoMagNav-v0", grid=grid).unwrapped)
        sb3_check_env(GeoMagNavEnv(grid=grid), warn=True)


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf]])
def test_non_finite_actions_are_refused(grid: FieldGrid, bad: list[float]) -> None:
    env = GeoMagNavEnv(grid=grid)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array(bad, dtype=np.float32))


def test_wrong_action_shapes_are_refused(grid: FieldGrid) -> None:
    env = GeoMagNavEnv(grid=grid)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(3, dtype=np.float32))
    core = NavCore(3, grid=grid)
    core.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        core.step(np.zeros((2, 2)))


def test_out_of_range_finite_actions_are_clipped(grid: FieldGrid) -> None:
    a, b = NavCore(1, grid=grid), NavCore(1, grid=grid)
    a.reset(seed=4)
    b.reset(seed=4)
    a.step(np.array([[7.0, -3.0]]))
    b.step(np.array([[1.0, -1.0]]))
    np.testing.assert_array_equal(a.state, b.state)


def test_config_errors() -> None:
    with pytest.raises(ValueError, match="unknown noise"):
        NavConfig().replace(noise="loud")
    with pytest.raises(ValueError, match="turn_mode"):
        NavConfig(turn_mode="sideways")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="unknown NavConfig"):
        NavConfig().replace(speed=3)


def test_noise_scales_are_drawn_per_episode(grid: FieldGrid) -> None:
    core = NavCore(2000, NavConfig(noise_scales=(0.0, 1.0)).replace(noise=100), grid, autoreset=False)
    obs = core.reset(seed=0)
    err = obs[:, :3] - grid.values(core.pos[:, 0], core.pos[:, 1])
    quiet, loud = core.noise_scale == 0.0, core.noise_scale == 1.0
    assert quiet.sum() > 800 and loud.sum() > 800 and (quiet | loud).all()
    assert np.abs(err[quiet]).max() < 1e-2  # float32 rounding only
    np.testing.assert_allclose(err[loud].std(axis=0), 100.0, rtol=0.08)


@pytest.mark.parametrize("offset_km", [0.0, 0.05])
def test_a_task_whose_start_already_meets_the_target_is_refused(grid: FieldGrid, offset_km: float) -> None:
    """start == target (or 50 m apart: the field differs by well under ζ·100 nT = 0.8 nT) "succeeded" in
    one step with SPL nan; random tasks, 100–500 km long, are unaffected."""
    start = _plane(grid, LUANDA)
    target = start + np.array([offset_km, 0.0])
    core = NavCore(2, grid=grid, autoreset=False)
    with pytest.raises(ValueError, match="task 1: its start already meets the target's signature"):
        core.reset(starts=np.array([start, start]), targets=np.array([_plane(grid, LOBITO), target]))
    env = GeoMagNavEnv(grid=grid)
    lat, lon = grid.region.to_latlon(*target)
    with pytest.raises(ValueError, match="task 0: its start already meets"):
        env.reset(options={"task": Task(LUANDA, (float(lat), float(lon)))})
    env.reset(seed=0)  # random tasks still start
    assert 100 <= env.core.dist_km[0] <= 500


@pytest.mark.parametrize("sigma", ["1e40", "1e6", 1e5 + 1])
def test_noise_beyond_the_field_itself_is_refused(sigma: str | float) -> None:
    with pytest.raises(ValueError, match="noise sigma must be at most 100000 nT"):
        parse_noise(sigma)
    assert parse_noise("1e5").sigma_nT == (1e5, 1e5, 1e5)


def test_gym_make_with_the_module_prefix_needs_no_import_first() -> None:
    """Gymnasium >= 1.0 loads no entry-point plugins; ``geomagnav:GeoMagNav-v0`` imports the package."""
    import subprocess
    import sys

    code = ("import sys, gymnasium as gym\n"
            "assert 'geomagnav' not in sys.modules\n"
            "env = gym.make('geomagnav:GeoMagNav-v0')\n"
            "print(type(env.unwrapped).__name__, env.spec.max_episode_steps)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == ["GeoMagNavEnv", "400"]


def _fly_fixed_turns(core: NavCore, starts: np.ndarray, targets: np.ndarray, steps: int = 30) -> np.ndarray:
    """The observations (steps + 1, N, obs_dim) of a reset on these tasks (seed 5) and a fixed turn sequence."""
    obs = [core.reset(seed=5, starts=starts, targets=targets)]
    for t in range(steps):
        obs.append(core.step(np.tile([math.sin(0.7 * t), 0.2], (core.num_envs, 1)))[0])
    return np.stack(obs)


def test_task_streams_fly_a_task_the_same_alone_as_among_others(grid: FieldGrid) -> None:
    # Everything random at once (noise with a curriculum of scales, a drifting heading error, the storm
    # and hard iron): task 4 and task 1 flown alone, in that order, read what they read among six tasks.
    cfg = NavConfig(sensor="heading-ref", heading_error_deg=2.0, noise=parse_noise(100.0), noise_scales=(0.5, 1.0),
                    external="storm", bias_nT=(50.0, 50.0, 0.0))
    tasks = NavCore(6, cfg, grid)
    tasks.reset(seed=1)
    starts, targets = tasks.pos.copy(), tasks.target.copy()
    together = _fly_fixed_turns(NavCore(6, cfg, grid, autoreset=False, task_streams=True), starts, targets)
    pick = [4, 1]
    alone = _fly_fixed_turns(NavCore(2, cfg, grid, autoreset=False, task_streams=True), starts[pick], targets[pick])
    np.testing.assert_array_equal(alone, together[:, pick])
    # The shared stream (training's) gives a task another flight in another batch.
    shared = _fly_fixed_turns(NavCore(2, cfg, grid, autoreset=False), starts[pick], targets[pick])
    assert not np.array_equal(shared, together[:, pick])


def test_task_streams_pair_noisy_and_noise_free_runs(grid: FieldGrid) -> None:
    # A task's initial heading is its stream's first draw: the same with and without noise; the noise
    # drawn per task has the model's statistics (as test_noise_statistics_match_the_model).
    tasks = NavCore(4000, NavConfig(), grid)
    tasks.reset(seed=2)
    starts, targets = tasks.pos.copy(), tasks.target.copy()
    heading = []
    for noise in ("none", "rm3100"):
        core = NavCore(4000, NavConfig(noise=parse_noise(noise)), grid, autoreset=False, task_streams=True)
        obs = core.reset(seed=0, starts=starts, targets=targets)
        heading.append(core.heading.copy())
    np.testing.assert_array_equal(*heading)
    err = obs[:, :3] - grid.values(starts[:, 0], starts[:, 1])
    np.testing.assert_allclose(err.std(axis=0), [44.3, 62.8, 117.2], rtol=0.05)


def test_task_streams_are_for_evaluation_only(grid: FieldGrid) -> None:
    with pytest.raises(ValueError, match="task_streams are for evaluation"):
        NavCore(2, NavConfig(), grid, task_streams=True)
