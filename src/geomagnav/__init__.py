"""geomagnav: map-free geomagnetic navigation on IGRF-14."""

import gymnasium as _gym

from geomagnav.cache import use_kernel_cache as _use_kernel_cache

__version__ = "0.1.0"

# before any module defines a kernel: numba's cache keyed on the whole source (geomagnav.cache)
_use_kernel_cache()

if "GeoMagNav-v0" not in _gym.registry:
    # The horizon matches NavConfig.max_steps (the core truncates at the same step).
    _gym.register("GeoMagNav-v0", entry_point="geomagnav.envs.gym_env:GeoMagNavEnv", max_episode_steps=400)
