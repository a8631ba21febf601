"""External variation of the field a magnetometer reads: a quiet-day (Sq) variation and a storm.

The static field of the grid (IGRF-14 core, or core and crust) is what a map-free navigator's
target signature holds; above it, currents in the ionosphere and the magnetosphere add a field that
varies in time (hours to days) and, over a task of a few hundred km, hardly in space. Both models
here are **spatially uniform over a task**: their latitude, longitude and field direction are those
of the task's start, and only time changes them. Time advances with the distance flown,
t = t0 + path_km · 1000 / speed_m_s (s), so a 4 km step at an AUV's 2 m/s lasts 33 min and a task
of a few hundred km spans hours to days. Components are geographic NED (X north, Y east, Z down) in
nT, like the grid's. ``NavConfig(external=...)`` (``--external none|quiet|storm``) selects a model;
:class:`geomagnav.envs.core.NavCore` evaluates it at the time of every measurement (the end of each
step, the start at reset) inside its step kernel, with the functions of this module.

## ``quiet``: the solar quiet daily variation Sq

The Sq field comes from the ionospheric dynamo currents of the dayside E region (~110 km): in each
hemisphere a current vortex, fixed in local time, its focus near ±30° latitude at about 11 LT,
counter-clockwise (seen from above) in the north and clockwise in the south. Below it, at a ground
or sea-level magnetometer (Yamazaki & Maute 2017, "Sq and EEJ — a review on the daily variation of
the geomagnetic field caused by ionospheric dynamo currents", Space Sci. Rev. 206, 299–405;
Campbell 2003, "Introduction to Geomagnetic Fields", 2nd ed., ch. 4):

- X rises around local noon equatorward of the focus (eastward overhead current) and falls poleward
  of it (westward current): its daily variation **reverses sign across the focus**; a few tens of nT;
- Y swings east in the morning and west in the afternoon in the northern hemisphere, the reverse in
  the southern (the vortex passes overhead from east to west); ~10–20 nT at mid latitudes;
- Z, under the vortex, points up in the north and down in the south near noon; ~10–20 nT;
- the variation lives on the dayside: the night is its baseline.

The parametric model here reproduces those features (a model with amplitudes of the documented
size, not a fit to observatory data). With λ the geographic latitude of the task's start,
κ = 90° / λ_f (the focus λ_f = 30°), LT the local mean solar time in hours,
LT = UT + longitude / 15° (the equation of time, ±16 min, is neglected), and the day phase
φ = π (LT − 11.5 h) / 14 h, inside the day window 4.5 to 18.5 LT (|φ| < π/2):

    ΔX = A_X cos λ cos(κ λ) · cos² φ
    ΔY = −A_Y cos λ sin(κ λ) · sin 2φ
    ΔZ = −A_Z cos λ sin(κ λ) · cos² φ

and 0 outside it. A_X = 30 nT, A_Y = 15 nT, A_Z = 20 nT (equinox, moderate solar activity). So
ΔX at noon is +30 nT on the equator, 0 at ±30°, −15 nT at ±45° (−8.9 nT at ±70°); the Y swing
peaks at 8 and 15 LT (±13 nT at ±30°); ΔZ at noon is −17 nT at 30°N and +17 nT at 30°S. In the
paper's region (10°S): noon ΔX = +25.6 nT, ΔZ = +9.8 nT, ΔY = −7.4 nT at 8 LT and +7.4 nT at
15 LT. Left out: the equatorial electrojet (up to ~100 nT more in X within ±3° of the dip
equator), the seasonal and solar-cycle changes of amplitude (a factor ~2) and of the focus
(±5°), the day-to-day variability (~30 %), the lunar variation L (~10 % of Sq) and the induced
part's enhancement near coasts.

## ``storm``: a geomagnetic storm on top of the quiet variation

``storm`` is the quiet variation above **plus** a storm (Sq flows during storms too). The storm is
a Dst-like disturbance D(t) of the horizontal field at the geomagnetic equator (Gonzalez et al.
1994, "What is a geomagnetic storm?", J. Geophys. Res. 99(A4), 5771–5792: an intense storm has
Dst ≤ −100 nT), with t the time since the storm's onset, in hours:

    D = 0                                                   t < 0
    D = +S                                                  0 ≤ t < T_i         (sudden commencement)
    D = S + (D_min − S) (1 − cos(π (t − T_i) / T_m)) / 2   T_i ≤ t < T_i + T_m (main phase)
    D = D_min exp(−(t − T_i − T_m) / τ)                     t ≥ T_i + T_m       (recovery)

S = +20 nT (the magnetopause's sudden compression, typically 10–30 nT), T_i = 3 h of initial
phase, T_m = 6 h of main phase down to D_min = −150 nT (an intense storm), and an exponential
recovery with τ = 12 h, between the 7.7 h of Burton, McPherron & Russell 1975 ("An empirical
relationship between interplanetary conditions and Dst", J. Geophys. Res. 80, 4204) and the
~19 h of O'Brien & McPherron 2000 (J. Geophys. Res. 105, 7707) for a ring current no longer
driven; a day after its minimum D is back to −20 nT, two days after to −3 nT. (Intense storms recover faster
first and slower later, Aguado et al. 2010: not modelled.)

The disturbance is the field of a uniform external source along the dipole axis (the ring current
seen from the ground; the degree-1 external term of geomagnetic field models) plus its induced
internal part, Q = i₁⁰ / q₁⁰ = 0.27 (Langel & Estes 1985, J. Geophys. Res. 90, 2495). At
geomagnetic latitude λ_m its horizontal part is D cos λ_m, its down part −D (1 − 2Q) / (1 + Q)
sin λ_m = −0.362 D sin λ_m. The horizontal part points along the local magnetic north, the
direction of the static field's horizontal component at the task's start (declination D₀):

    ΔX = D cos λ_m cos D₀,   ΔY = D cos λ_m sin D₀,   ΔZ = −0.362 D sin λ_m.

(Geomagnetic north, along the dipole's meridian, differs from the local magnetic north by the
non-dipole part of the field, a few degrees in most places; the local direction is what a
magnetometer's H shrinks along.) λ_m is computed from the IGRF-14 dipole of 2025.0
(g₁⁰, g₁¹, h₁¹ = −29350.0, −1410.3, 4545.5 nT: north geomagnetic pole 80.79°N, 72.76°W), whatever
the grid's date. In the paper's region (λ_m ≈ −9.5°, declination −6.5° to −0.2°) the storm's minimum takes
148 nT off H and adds ΔZ = −9 nT.

The storm's timing is drawn per episode: the time of its minimum (the end of its main phase,
T_i + T_m = 9 h after the onset) is **uniform over the task's straight flight time**
T* = straight_km · 1000 / speed_m_s from the episode's start (a 300 km task at 2 m/s: 41.7 h). So
every storm peaks while the vehicle is on its way, anywhere from its start (it begins inside the
main phase, its first measurement already disturbed) to where a straight flight would arrive (its
end game in the main phase); a longer flight than the straight one ends in the recovery.

## Start time, and the stream these are drawn from

Each episode's start time t0 (UTC, seconds of the day) is drawn uniform in [0, 86400) s when
``external`` is not ``none``. Only the time of day matters to these models: no season, no date.

t0, the storm's timing and the bias's signs come from a stream of their own, derived from the env's
``np_random`` when it is seeded (its state hashed; nothing is drawn from it): the tasks, headings
and noise of a seed are the same with and without disturbances, so runs with and without them are
paired (the same noise draws, step for step), and without them the env draws exactly what it drew
before they existed. The derived stream is part of the core's checkpoint state.
"""

from __future__ import annotations

import math
from typing import Literal

import numba
import numpy as np

External = Literal["none", "quiet", "storm"]
EXTERNALS: tuple[External, ...] = ("none", "quiet", "storm")
#: The kernel's code for each model.
EXTERNAL_CODE = {"none": 0, "quiet": 1, "storm": 2}

DAY_S = 86_400.0
#: Seconds of local time per degree of longitude (24 h / 360°).
S_PER_DEG_LON = 240.0

# Sq (quiet) --------------------------------------------------------------------------------------
SQ_AMPLITUDE_NT = (30.0, 15.0, 20.0)
"""A_X, A_Y, A_Z (nT)."""
SQ_FOCUS_DEG = 30.0
"""Latitude of the Sq current focus λ_f (degrees, either hemisphere)."""
SQ_PEAK_LT_H = 11.5
"""Local time of the vortex centre, the noon peak of X and Z (h)."""
SQ_DAY_H = 14.0
"""Length of the day window (h): 4.5 to 18.5 LT."""

# storm -------------------------------------------------------------------------------------------
STORM_SC_NT = 20.0
"""S: the sudden commencement's step of D (nT)."""
STORM_INITIAL_H = 3.0
"""T_i: the initial phase (h)."""
STORM_MAIN_H = 6.0
"""T_m: the main phase (h)."""
STORM_DST_MIN_NT = -150.0
"""D_min: the storm's minimum of D (nT)."""
STORM_RECOVERY_TAU_H = 12.0
"""τ: the e-folding time of the recovery (h)."""
STORM_INDUCED_Q = 0.27
"""Q: the induced internal part of the degree-1 external field, relative to the external one."""
STORM_Z_FACTOR = (1.0 - 2.0 * STORM_INDUCED_Q) / (1.0 + STORM_INDUCED_Q)
"""ΔZ = −STORM_Z_FACTOR · D sin λ_m (0.362)."""
DIPOLE_2025_NT = (-29350.0, -1410.3, 4545.5)
"""g₁⁰, g₁¹, h₁¹ of IGRF-14 at 2025.0 (nT), for the geomagnetic latitude."""


def check_external(name: str) -> External:
    """``name`` itself if it is one of :data:`EXTERNALS`; ValueError (one line) otherwise."""
    if name not in EXTERNALS:
        raise ValueError(f"unknown external variation {name!r}: use 'none', 'quiet' or 'storm'")
    return name  # type: ignore[return-value]


# ------------------------------------------------------------------------- what is constant over a task
def sq_latitude_factors(lat_deg: np.ndarray | float) -> np.ndarray:
    """(..., 3): the Sq amplitudes at geographic latitude ``lat_deg`` (degrees), nT:
    (A_X cos λ cos κλ, −A_Y cos λ sin κλ, −A_Z cos λ sin κλ), to be multiplied by cos² φ, sin 2φ and
    cos² φ of :func:`sq_day_profile`."""
    lat = np.radians(np.asarray(lat_deg, dtype=np.float64))
    kappa = 90.0 / SQ_FOCUS_DEG
    c, ck, sk = np.cos(lat), np.cos(kappa * lat), np.sin(kappa * lat)
    ax, ay, az = SQ_AMPLITUDE_NT
    return np.stack([ax * c * ck, -ay * c * sk, -az * c * sk], axis=-1)


def geomagnetic_latitude(lat_deg: np.ndarray | float, lon_deg: np.ndarray | float) -> np.ndarray:
    """Geomagnetic (centred-dipole) latitude in degrees of geographic points (degrees), from the
    IGRF-14 dipole of 2025.0 (:data:`DIPOLE_2025_NT`; geodetic latitude taken as geocentric, an
    error under 0.2°)."""
    g10, g11, h11 = DIPOLE_2025_NT
    b0 = math.sqrt(g10 * g10 + g11 * g11 + h11 * h11)
    pole_lat = math.asin(-g10 / b0)  # the north geomagnetic pole (the dipole's axis, boreal end)
    pole_lon = math.atan2(-h11, -g11)
    lat, lon = np.radians(np.asarray(lat_deg, dtype=np.float64)), np.radians(np.asarray(lon_deg, dtype=np.float64))
    s = np.sin(lat) * math.sin(pole_lat) + np.cos(lat) * math.cos(pole_lat) * np.cos(lon - pole_lon)
    return np.degrees(np.arcsin(np.clip(s, -1.0, 1.0)))


def storm_axes(lat_deg: np.ndarray | float, lon_deg: np.ndarray | float,
               declination_rad: np.ndarray | float) -> np.ndarray:
    """(..., 3): the storm's field per nT of D at a point (degrees) whose static field has the
    declination ``declination_rad``: (cos λ_m cos D₀, cos λ_m sin D₀, −0.362 sin λ_m), unitless."""
    lam, dec = np.broadcast_arrays(np.radians(geomagnetic_latitude(lat_deg, lon_deg)),
                                   np.asarray(declination_rad, dtype=np.float64))
    return np.stack([np.cos(lam) * np.cos(dec), np.cos(lam) * np.sin(dec), -STORM_Z_FACTOR * np.sin(lam)], axis=-1)


# ------------------------------------------------------------------------- what changes with time (compiled)
@numba.njit(cache=True)
def sq_day_profile(lt_h: float) -> tuple[float, float]:  # pragma: no cover - compiled
    """(cos² φ, sin 2φ) at local time ``lt_h`` (hours in [0, 24)), 0 outside the day window."""
    phi = math.pi * (lt_h - SQ_PEAK_LT_H) / SQ_DAY_H
    if abs(phi) >= 0.5 * math.pi:
        return 0.0, 0.0
    c = math.cos(phi)
    return c * c, math.sin(2.0 * phi)


@numba.njit(cache=True)
def storm_dst(t_h: float) -> float:  # pragma: no cover - compiled
    """D (nT) ``t_h`` hours after the storm's onset (0 before it)."""
    if t_h < 0.0:
        return 0.0
    if t_h < STORM_INITIAL_H:
        return STORM_SC_NT
    t = t_h - STORM_INITIAL_H
    if t < STORM_MAIN_H:
        return STORM_SC_NT + (STORM_DST_MIN_NT - STORM_SC_NT) * 0.5 * (1.0 - math.cos(math.pi * t / STORM_MAIN_H))
    return STORM_DST_MIN_NT * math.exp(-(t - STORM_MAIN_H) / STORM_RECOVERY_TAU_H)


@numba.njit(cache=True)
def external_ned(out, lt0_s, elapsed_s, onset_s, sq, axes, storm):  # pragma: no cover - compiled
    """Write the external field (X, Y, Z) nT into ``out`` (3,), ``elapsed_s`` seconds after a start
    whose local time was ``lt0_s`` (s), the storm's onset ``onset_s`` seconds after the start;
    ``sq``, ``axes``: :func:`sq_latitude_factors`, :func:`storm_axes` of the task; ``storm``: add it."""
    bell, swing = sq_day_profile(((lt0_s + elapsed_s) % DAY_S) / 3600.0)
    out[0] = sq[0] * bell
    out[1] = sq[1] * swing
    out[2] = sq[2] * bell
    if storm:
        d = storm_dst((elapsed_s - onset_s) / 3600.0)
        for i in range(3):
            out[i] += d * axes[i]


# ------------------------------------------------------------------------- NumPy views (tests, analysis)
def quiet_variation(lat_deg: np.ndarray | float, lon_deg: np.ndarray | float,
                    t_utc_s: np.ndarray | float) -> np.ndarray:
    """(..., 3) the Sq variation (X, Y, Z) nT at geographic points (degrees) at UTC time ``t_utc_s``
    (seconds; only the time of day matters)."""
    lat, lon, t = np.broadcast_arrays(*(np.asarray(v, dtype=np.float64) for v in (lat_deg, lon_deg, t_utc_s)))
    sq = sq_latitude_factors(lat).reshape(-1, 3)
    out = np.empty_like(sq)
    _quiet_many(out, (lon * S_PER_DEG_LON).ravel(), t.ravel(), sq)
    return out.reshape(*lat.shape, 3)


@numba.njit(cache=True)
def _quiet_many(out, lt0_s, t_s, sq):  # pragma: no cover - compiled
    no_axes = np.zeros(3)
    for k in range(out.shape[0]):
        external_ned(out[k], lt0_s[k], t_s[k], 0.0, sq[k], no_axes, False)


def storm_variation(t_since_onset_s: np.ndarray | float, lat_deg: float, lon_deg: float,
                    declination_rad: float) -> np.ndarray:
    """(..., 3) the storm's part alone (X, Y, Z) nT, ``t_since_onset_s`` seconds after its onset at a
    point (degrees) whose static field has the declination ``declination_rad`` (``storm`` adds
    :func:`quiet_variation`)."""
    t = np.asarray(t_since_onset_s, dtype=np.float64)
    d = np.array([storm_dst(float(x) / 3600.0) for x in t.ravel()]).reshape(t.shape)
    return d[..., None] * storm_axes(lat_deg, lon_deg, declination_rad)
