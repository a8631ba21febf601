"""geomagnav: map-free geomagnetic navigation on IGRF-14."""

import gymnasium as _gym

__version__ = "0.1.0"

if "GeoMagNav-v0" not in _gym.registry:
    # The horizon matches NavConfig.max_steps (the core truncates at the same step).
    _gym.register("GeoMagNav-v0", entry_point="geomagnav.envs.gym_env:GeoMagNavEnv", max_episode_steps=400)
