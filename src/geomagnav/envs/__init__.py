"""The navigation POMDP: batched core, Gymnasium env, SB3 VecEnv, tasks, noise."""

from geomagnav.envs.config import NavConfig
from geomagnav.envs.core import NavCore
from geomagnav.envs.noise import NoiseModel, parse_noise
from geomagnav.envs.tasks import Task

ENV_ID = "GeoMagNav-v0"

__all__ = ["ENV_ID", "NavConfig", "NavCore", "NoiseModel", "Task", "parse_noise"]
