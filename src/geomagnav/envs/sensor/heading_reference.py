"""``heading-ref``: a hull-fixed magnetometer resolved into NED by a heading reference with an error.

A real vehicle carries a heading reference (a gyrocompass, a fibre-optic INS, a dual-antenna fix at the
surface). Its magnetometer reads the body axes as ``strapdown``'s does (noise and a bias per body axis),
and the vehicle resolves that reading into NED with the heading its reference gives, φ̂ = φ + ε. The
reading is then the true NED field turned by the error ε,

    X̂ = X cos ε − Y sin ε,   Ŷ = X sin ε + Y cos ε,   Ẑ = Z,

(noise and bias resolved the same way), and the vehicle observes φ̂ too, as observation 6. With ε = 0
the reading is ``ned``'s bit for bit (without noise; with it, the noise is the body axes' resolved). Its
first six columns are a NED observation, so every navigator made for ``ned`` flies with it (ignoring the
heading). It also gives the hull's own reading back exactly, turned back by the observed heading (the error
cancels: the reading was resolved with that very heading), so every navigator made for ``strapdown`` flies
with it too (:mod:`geomagnav.agents.referenced`), blind to the error.

The error is a per-episode offset plus a Gauss–Markov drift whose correlation scale is a distance
flown (:class:`~geomagnav.envs.config.NavConfig`): ``heading_error_deg`` the offset's 1σ (``--heading-error
DEG``), the drift's stationary 1σ :data:`DRIFT_FRACTION` of it, decorrelating over
``heading_drift_km``; after a step of length L,

    drift ← ρ · drift + √(1 − ρ²) · σ_drift · w,   ρ = exp(−L / heading_drift_km),   w ~ N(0, 1).

Both are drawn from a stream of their own, derived from the env's generator without drawing from it, so
that the tasks, initial headings and noise are those of the same seed under ``ned``. A heading error ε
puts about H·ε into X and Y: H ≈ 20,600 nT in the paper's region, 36 nT at 0.1°, 360 nT at 1°.
"""

from geomagnav.envs.sensor.base import MEASURE_REFERENCED, Sensor

#: The drift's stationary 1σ as a fraction of the offset's (a reference aligned once at the start and then
#: drifting less than its alignment error, as a fibre-optic INS between fixes).
DRIFT_FRACTION = 0.5
#: Default correlation distance of the drift (km): ~25 steps of 4 km, a few hours at an AUV's 2 m/s.
DRIFT_KM = 100.0

HEADING_REF = Sensor(name="heading-ref", summary="a hull-fixed magnetometer resolved into NED by a heading "
                     "reference with an error (--heading-error DEG); observes that heading", reading="ned",
                     measure=MEASURE_REFERENCED, observes_heading=True, model_suffix="-heading-ref",
                     extends="ned", recovers="strapdown", default_inputs="estimator-uncertainty-heading")
