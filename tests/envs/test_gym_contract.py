"""GeoMagNav-v0's contract on misuse: reset options are checked, and stepping needs a reset first."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import geomagnav  # noqa: F401 - registers GeoMagNav-v0
from geomagnav.envs import Task
from geomagnav.envs.gym_env import RESET_OPTIONS, GeoMagNavEnv
from geomagnav.field import FieldGrid

LUANDA, LOBITO = (-8.8383, 13.2344), (-12.3644, 13.5364)
ACTION = np.array([0.1, 0.0], dtype=np.float32)


def _one_line(exc: pytest.ExceptionInfo[BaseException]) -> str:
    message = str(exc.value)
    assert message and "\n" not in message
    return message


def test_an_unknown_option_is_refused_naming_it_and_the_accepted_ones(grid: FieldGrid) -> None:
    env = gym.make("GeoMagNav-v0", grid=grid)
    with pytest.raises(ValueError, match=r"unknown reset option\(s\) 'bogus'; accepted keys: task") as exc:
        env.reset(options={"bogus": 1})
    _one_line(exc)
    with pytest.raises(ValueError, match=r"'Task', 'tsak'; accepted keys: task"):  # a misspelt task is no random one
        env.reset(options={"task": None, "tsak": Task(LUANDA, LOBITO), "Task": 1})
    assert RESET_OPTIONS == ("task",)


@pytest.mark.parametrize("options", [[("task", None)], "task", 1, ("task",), object()])
def test_options_that_are_not_a_dict_are_refused(grid: FieldGrid, options: object) -> None:
    env = GeoMagNavEnv(grid=grid)
    refused = r"^reset options must be a dict or None, got \w+; accepted keys: task$"
    with pytest.raises(ValueError, match=refused) as exc:
        env.reset(options=options)  # type: ignore[arg-type]
    _one_line(exc)


def test_a_task_option_that_is_not_a_task_is_refused(grid: FieldGrid) -> None:
    env = GeoMagNavEnv(grid=grid)
    with pytest.raises(ValueError, match=r"options\['task'\] must be a geomagnav Task, got tuple"):
        env.reset(options={"task": (LUANDA, LOBITO)})


@pytest.mark.parametrize("options", [None, {}, {"task": None}])
def test_no_task_draws_a_random_one(grid: FieldGrid, options: dict | None) -> None:
    env = GeoMagNavEnv(grid=grid)
    obs, info = env.reset(seed=4, options=options)
    reference, _ = GeoMagNavEnv(grid=grid).reset(seed=4)
    np.testing.assert_array_equal(obs, reference)  # the same draw whichever way "no task" is said
    assert 100 <= info["distance_km"] <= 500


def test_a_given_task_runs_that_task(grid: FieldGrid) -> None:
    env = gym.make("GeoMagNav-v0", grid=grid)
    _, info = env.reset(seed=0, options={"task": Task(LUANDA, LOBITO)})
    np.testing.assert_allclose(info["position_km"], grid.region.to_plane(*LUANDA))
    env.step(ACTION)


@pytest.mark.parametrize("made", ["unwrapped", "direct"])
def test_stepping_before_the_first_reset_raises(grid: FieldGrid, made: str) -> None:
    """Unchecked, the unwrapped env reported r = 0, terminated = True: the core's state before any episode."""
    env = gym.make("GeoMagNav-v0", grid=grid).unwrapped if made == "unwrapped" else GeoMagNavEnv(grid=grid)
    with pytest.raises(gym.error.ResetNeeded, match=r"call reset\(\) first") as exc:
        env.step(ACTION)
    _one_line(exc)
    env.reset(seed=0)
    obs, reward, terminated, truncated, _ = env.step(ACTION)
    assert obs.shape == (6,) and np.isfinite(reward) and not terminated and not truncated


def test_the_made_env_refuses_a_step_before_reset_too(grid: FieldGrid) -> None:
    with pytest.raises(gym.error.ResetNeeded):
        gym.make("GeoMagNav-v0", grid=grid).step(ACTION)


def test_a_refused_reset_leaves_no_episode_to_step(grid: FieldGrid) -> None:
    env = GeoMagNavEnv(grid=grid)
    env.reset(seed=0)
    env.step(ACTION)
    with pytest.raises(ValueError, match="already meets"):  # start == target: refused by the core
        env.reset(options={"task": Task(LUANDA, LUANDA)})
    with pytest.raises(gym.error.ResetNeeded):
        env.step(ACTION)
    env.reset(seed=1)
    env.step(ACTION)


def test_bad_options_leave_a_running_episode_as_it_was(grid: FieldGrid) -> None:
    """Options are checked before anything is reset or drawn: the episode under way goes on unchanged."""
    env, twin = GeoMagNavEnv(grid=grid), GeoMagNavEnv(grid=grid)
    for e in (env, twin):
        e.reset(seed=2)
        e.step(ACTION)
    with pytest.raises(ValueError):
        env.reset(seed=9, options={"bogus": 1})
    a, b = env.step(ACTION), twin.step(ACTION)
    np.testing.assert_array_equal(a[0], b[0])
    assert a[1:4] == b[1:4] and a[4]["steps"] == b[4]["steps"] == 2
