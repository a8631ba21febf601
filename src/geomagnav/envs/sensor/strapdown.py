"""``strapdown``: a level three-axis magnetometer fixed to the hull, with no heading reference.

With φ the vehicle's heading (clockwise from grid north, the env's convention) it reads

    B_fwd = X cos φ + Y sin φ,   B_right = −X sin φ + Y cos φ,   B_down = Z,

its noise and a bias drawn per body axis. Since X = H cos D and Y = H sin D (H the horizontal intensity,
D the declination), B_fwd = H cos(φ − D) and B_right = −H sin(φ − D): the reading gives the vehicle its
*magnetic* heading φ − D = atan2(−B_right, B_fwd), and the rotation-invariant H and Z, but not D itself
(:func:`geomagnav.envs.sensor.frames.magnetic_frame`).
"""

from geomagnav.envs.sensor.base import MEASURE_BODY, Sensor

STRAPDOWN = Sensor(name="strapdown", summary="a level magnetometer fixed to the hull, (forward, right, down), "
                   "no heading reference", reading="body", measure=MEASURE_BODY, model_suffix="-strapdown",
                   default_inputs="strapdown-world")
