"""The strapdown magnetometer: body-axis readings, body-axis noise, the checkers, stored envs."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest

from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.sensor import body_from_ned, magnetic_frame, ned_from_body
from geomagnav.envs.tasks import place_task
from geomagnav.field import FieldGrid

SQRT3_2 = math.sqrt(3.0) / 2.0


def test_body_axes_by_hand() -> None:
    """(X, Y, Z) = (20000, −1000, −22000) nT read by a vehicle heading north, east and 30° east of north."""
    b = np.array([20000.0, -1000.0, -22000.0])
    np.testing.assert_allclose(body_from_ned(b, 0.0), b)
    np.testing.assert_allclose(body_from_ned(b, math.pi / 2), [-1000.0, -20000.0, -22000.0], atol=1e-9)
    np.testing.assert_allclose(body_from_ned(b, math.pi / 6),
                               [20000 * SQRT3_2 - 500.0, -10000.0 - 1000 * SQRT3_2, -22000.0])
    np.testing.assert_allclose(ned_from_body(body_from_ned(b, 2.0), 2.0), b)


def test_magnetic_heading_is_the_heading_less_the_declination() -> None:
    """H = 21000 nT, D = −5°: a vehicle heading 40° east of grid north reads a magnetic heading of 45°."""
    d, h = math.radians(-5.0), 21000.0
    body = body_from_ned(np.array([h * math.cos(d), h * math.sin(d), -22000.0]), math.radians(40.0))
    obs = np.concatenate([body, [3000.0, 4000.0, -1.0]])[None]
    heading = np.empty(1)  # the magnetic heading plus the target's declination D_t = atan2(4000, 3000)
    np.testing.assert_allclose(magnetic_frame(obs, heading), [[21000.0, 0.0, -22000.0, 5000.0, 0.0, -1.0]])
    assert math.degrees(float(heading[0] - math.atan2(4000.0, 3000.0))) == pytest.approx(45.0)


def _core_after_heading(grid: FieldGrid, a0: float, noise: str = "none") -> NavCore:
    """A strapdown core whose vehicle has flown one 4 km step on the absolute heading π·a0."""
    cfg = NavConfig(sensor="strapdown", turn_mode="absolute").replace(noise=noise)
    core = NavCore(1, cfg, grid, autoreset=False)
    task = place_task(grid.region, "Luanda", "Lobito")
    core.reset(seed=0, starts=np.array([grid.region.to_plane(*task.start)]),
               targets=np.array([grid.region.to_plane(*task.target)]))
    core.step(np.array([[a0, 0.0]]))
    return core


@pytest.mark.parametrize("a0", [0.0, 0.5, 1.0 / 6.0], ids=["north", "east", "30deg"])
def test_strapdown_reading_is_the_field_in_body_axes(grid: FieldGrid, a0: float) -> None:
    core = _core_after_heading(grid, a0)
    assert core.heading[0] == pytest.approx(math.pi * a0)
    x, y, z = grid.value(*core.pos[0])
    by_hand = {0.0: [x, y, z], 0.5: [y, -x, z],
               1.0 / 6.0: [x * SQRT3_2 + y / 2, -x / 2 + y * SQRT3_2, z]}[a0]
    np.testing.assert_allclose(core.obs[0, :3], by_hand, rtol=1e-9, atol=1e-6)  # float64 rotations, two orders
    np.testing.assert_allclose(core.obs[0, 3:], core.bt[0])  # the target's signature stays NED


def test_ned_stays_the_default_reading(grid: FieldGrid) -> None:
    assert NavConfig().sensor == "ned"
    core = NavCore(1, NavConfig(turn_mode="absolute"), grid, autoreset=False)
    core.reset(seed=0)
    core.step(np.array([[0.5, 0.0]]))
    np.testing.assert_allclose(core.obs[0, :3], grid.value(*core.pos[0]))


def test_noise_is_drawn_per_body_axis(grid: FieldGrid) -> None:
    """RM3100's σ (44.3, 62.8, 117.2) nT apply to forward, right, down; resolved in NED the horizontal
    noise of random headings is the mixture, σ = √((44.3² + 62.8²) / 2) = 54.3 nT on both axes."""
    core = NavCore(4000, NavConfig(sensor="strapdown").replace(noise="rm3100"), grid, autoreset=False)
    for step in range(2):  # the reset's measurement (NumPy) and a step's (the numba kernel)
        obs = core.reset(seed=0) if step == 0 else core.step(np.zeros((4000, 2)))[0]
        truth = grid.values(core.pos[:, 0], core.pos[:, 1])
        body_err = obs[:, :3] - body_from_ned(truth, core.heading)
        np.testing.assert_allclose(body_err.std(axis=0), [44.3, 62.8, 117.2], rtol=0.05)
        ned_err = ned_from_body(obs[:, :3], core.heading) - truth
        np.testing.assert_allclose(ned_err.std(axis=0), [54.3, 54.3, 117.2], rtol=0.05)


def test_gymnasium_checker_passes_with_the_strapdown_sensor(grid: FieldGrid) -> None:
    from gymnasium.utils.env_checker import check_env

    env = gym.make("GeoMagNav-v0", grid=grid, sensor="strapdown").unwrapped
    assert env.config.sensor == "strapdown"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env)


def test_unknown_sensors_are_refused() -> None:
    with pytest.raises(ValueError, match="unknown sensor 'body'"):
        NavConfig(sensor="body")  # type: ignore[arg-type]

