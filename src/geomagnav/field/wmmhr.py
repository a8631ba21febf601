"""WMMHR2025 (NOAA's World Magnetic Model High Resolution) in NED components, synthesised here from
the coefficient file the ``wmmhr`` package ships.

WMMHR2025 is the core field to degree 15 with its secular variation (epoch 2025.0, valid from
2024-11-13 to 2030-01-01) plus the crustal field from degree 16 to 133 (static: no secular
variation), wavelengths 2πR/n down to ~300 km. The coefficients are read from
``wmmhr/coefs/WMMHR.COF`` inside the installed package: nothing is downloaded.

Why hand-written, not the package's calculator (``wmmhr.wmmhr_calc``): it sums the 9045 terms as
NumPy array operations in a Python loop and costs 520–1100 µs a point on this machine even in
vectorized batches of 2000 to 10,000 points (measured on 2 shared cores; another measurement
gave ~670 µs), so the ~57,000 points of a 10°×10° synthesis grid would take 30–60 s. The numba
kernel below makes the same sum in 11–14 µs a point, 38–87× faster (``geomagnav bench --suite
wmmhr``; ``python -m analysis.wmmhr_check``), and agrees with the calculator to ~1e-9 nT
(``tests/field/test_wmmhr.py`` checks 0.1 nT at 60 random points worldwide, heights and dates).

The synthesis follows the package step by step, so that the two agree to rounding:

- geodetic (latitude, height above the WGS 84 ellipsoid) to geocentric (radius r, latitude β),
  Langel (1987) eqs. 52–57 as ``geomaglib.util.geod_to_geoc_lat`` writes them;
- Schmidt semi-normalized associated Legendre functions P_n^m(sin β) and their derivatives with
  respect to colatitude by the standard column recursion (the diagonal P_m^m from P_{m-1}^{m-1});
- the spherical components B_r = Σ (n+1)(a/r)^(n+2) (g cos mλ + h sin mλ) P_n^m,
  B_θ = −Σ (a/r)^(n+2) (g cos mλ + h sin mλ) dP_n^m/dθ,
  B_λ = Σ (a/r)^(n+2) m (g sin mλ − h cos mλ) P_n^m / sin θ, a = 6371.2 km;
- rotated by β − latitude into geodetic north, east and down (X, Y, Z);
- coefficients advanced from the epoch by their secular variation to the date's decimal year,
  counted as the package counts it: year + (day of year − 1) / (days in that year).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from datetime import date, datetime
from functools import lru_cache
from importlib import resources

import numba
import numpy as np

#: Highest degree of the model, and the highest of its core part (the rest is crust).
WMMHR_DEGREE = 133
WMMHR_CORE_DEGREE = 15
#: The end of the model's validity: five years after its epoch (the package refuses this date).
WMMHR_LAST = date(2030, 1, 1)
# Reference radius of the expansion and the WGS 84 ellipsoid (km), as geomaglib uses them.
_A_REF_KM = 6371.2
_WGS84_A_KM = 6378.137
_WGS84_B_KM = _WGS84_A_KM * (1.0 - 1.0 / 298.257223563)
# Points per block of the kernel: the recursion over n runs for a block at once, an inner loop
# that numba vectorizes, instead of one point's serial chain of dependent multiplications.
_BLOCK = 64


@dataclass(frozen=True)
class WMMHRCoefficients:
    """The coefficient file: Gauss coefficients (nT) and their secular variation (nT/year), each
    an array [m, n] (order first: the kernel walks n for fixed m), zero where m > n."""

    epoch: float
    first_date: date
    g: np.ndarray
    h: np.ndarray
    g_sv: np.ndarray
    h_sv: np.ndarray

    def at(self, year: float) -> tuple[np.ndarray, np.ndarray]:
        """(g, h) advanced to the decimal ``year`` by the secular variation."""
        dt = year - self.epoch
        return self.g + dt * self.g_sv, self.h + dt * self.h_sv


@lru_cache(maxsize=1)
def wmmhr_coefficients() -> WMMHRCoefficients:
    """Read ``WMMHR.COF`` from the installed ``wmmhr`` package (once a process)."""
    text = (resources.files("wmmhr") / "coefs" / "WMMHR.COF").read_text()
    header, *lines = text.splitlines()
    epoch, _name, first = header.split()
    month, day, year = (int(x) for x in first.split("/"))
    rows = np.array([[float(x) for x in line.split()] for line in lines
                     if line.strip() and not line.startswith("9999")])
    n, m = rows[:, 0].astype(int), rows[:, 1].astype(int)
    if n.max() != WMMHR_DEGREE or len(rows) != WMMHR_DEGREE * (WMMHR_DEGREE + 3) // 2:
        raise ValueError(f"unexpected WMMHR coefficient file: degree {n.max()}, {len(rows)} rows")
    arrays = []
    for column in range(2, 6):
        a = np.zeros((WMMHR_DEGREE + 1, WMMHR_DEGREE + 1))
        a[m, n] = rows[:, column]
        arrays.append(a)
    return WMMHRCoefficients(float(epoch), date(year, month, day), *arrays)


def decimal_year(when: date | datetime) -> float:
    """The date as the ``wmmhr`` package counts years: year + (day of year − 1) / days in the year."""
    days = 366 if date(when.year, 12, 31).timetuple().tm_yday == 366 else 365
    return when.year + (when.timetuple().tm_yday - 1) / days


def check_wmmhr_date(when: date | datetime) -> date:
    """The date, or ValueError when WMMHR2025 does not cover it (2024-11-13 to, not including,
    2030-01-01: the package's own limits)."""
    day = when.date() if isinstance(when, datetime) else when
    first = wmmhr_coefficients().first_date
    if not first <= day < WMMHR_LAST:
        raise ValueError(f"date {day} outside WMMHR2025's span ({first} to {WMMHR_LAST}, exclusive)")
    return day


def wmmhr_ned(lat: np.ndarray | float, lon: np.ndarray | float, height_km: np.ndarray | float,
              when: date | datetime, n_min: int = 1, n_max: int = WMMHR_DEGREE) -> np.ndarray:
    """WMMHR2025 at geodetic points: array (..., 3) of X north, Y east, Z down in nT.

    ``lat``, ``lon`` in degrees and ``height_km`` above the WGS 84 ellipsoid (broadcast together);
    ``when`` within the model's span. Degrees ``n_min`` to ``n_max`` only: the whole model by
    default, its core with ``n_max`` = :data:`WMMHR_CORE_DEGREE`, its crust with ``n_min`` =
    :data:`WMMHR_CORE_DEGREE` + 1. Not at the geographic poles (the east component divides by cos β).
    """
    day = check_wmmhr_date(when)
    if not 1 <= n_min <= n_max <= WMMHR_DEGREE:
        raise ValueError(f"degrees must satisfy 1 <= n_min <= n_max <= {WMMHR_DEGREE}, got {n_min}..{n_max}")
    lat, lon, height = np.broadcast_arrays(np.asarray(lat, dtype=float), np.asarray(lon, dtype=float),
                                           np.asarray(height_km, dtype=float))
    if np.any(np.abs(lat) >= 90.0):
        raise ValueError("WMMHR synthesis needs latitudes inside (-90, 90) degrees")
    g, h = wmmhr_coefficients().at(decimal_year(day))
    out = np.empty((lat.size, 3))
    _synthesize(np.radians(lat.ravel()), np.radians(lon.ravel()), np.ascontiguousarray(height.ravel()),
                g, h, n_min, n_max, out)
    return out.reshape((*lat.shape, 3))


@numba.njit(cache=True)
def _synthesize(lat: np.ndarray, lon: np.ndarray, height: np.ndarray, g: np.ndarray, h: np.ndarray,
                n_min: int, n_max: int, out: np.ndarray) -> None:
    """The spherical-harmonic sum of degrees n_min..n_max at geodetic points (radians, km) into
    ``out`` (N, 3) as X, Y, Z in nT; ``g``, ``h`` indexed [m, n] (see the module docstring)."""
    a2, b2 = _WGS84_A_KM * _WGS84_A_KM, _WGS84_B_KM * _WGS84_B_KM
    e2, e4 = 1.0 - b2 / a2, 1.0 - (b2 / a2) ** 2
    root = np.sqrt(np.arange((n_max + 1) * (n_max + 1), dtype=np.float64))
    for start in range(0, lat.shape[0], _BLOCK):
        k = min(start + _BLOCK, lat.shape[0]) - start
        cos_t, sin_t, psi = np.empty(k), np.empty(k), np.empty(k)  # colatitude θ = 90° − β; ψ = β − lat
        power = np.empty((n_max + 1, k))  # (a/r)^(n+2)
        cos_m, sin_m = np.empty((n_max + 1, k)), np.empty((n_max + 1, k))
        for i in range(k):
            phi, alt = lat[start + i], height[start + i]
            s2 = math.sin(phi) ** 2
            t = alt * math.sqrt(a2 * (1.0 - s2) + b2 * s2)
            beta = math.atan((t + b2) / (t + a2) * math.tan(phi))
            r = math.sqrt(alt * alt + 2.0 * t + a2 * (1.0 - e4 * s2) / (1.0 - e2 * s2))
            cos_t[i], sin_t[i], psi[i] = math.sin(beta), math.cos(beta), beta - phi
            ratio = _A_REF_KM / r
            power[0, i] = ratio * ratio
            for n in range(1, n_max + 1):
                power[n, i] = power[n - 1, i] * ratio
            c1, s1 = math.cos(lon[start + i]), math.sin(lon[start + i])
            cos_m[0, i], sin_m[0, i] = 1.0, 0.0
            for m in range(1, n_max + 1):  # cos mλ, sin mλ by the angle-sum recursion
                cos_m[m, i] = cos_m[m - 1, i] * c1 - sin_m[m - 1, i] * s1
                sin_m[m, i] = cos_m[m - 1, i] * s1 + sin_m[m - 1, i] * c1
        north, east, down = np.zeros(k), np.zeros(k), np.zeros(k)
        p_mm, dp_mm = np.ones(k), np.zeros(k)  # P_m^m and dP_m^m/dθ; P_0^0 = 1
        p1, p2, d1, d2 = np.empty(k), np.empty(k), np.empty(k), np.empty(k)  # P_{n-1}, P_{n-2} and d/dθ
        for m in range(n_max + 1):
            if m == 1:
                for i in range(k):
                    p_mm[i], dp_mm[i] = sin_t[i], cos_t[i]
            elif m > 1:
                f = math.sqrt((2.0 * m - 1.0) / (2.0 * m))
                for i in range(k):
                    p_new = f * sin_t[i] * p_mm[i]
                    dp_mm[i] = f * (sin_t[i] * dp_mm[i] + cos_t[i] * p_mm[i])
                    p_mm[i] = p_new
            for i in range(k):
                p1[i], d1[i], p2[i], d2[i] = p_mm[i], dp_mm[i], 0.0, 0.0
            for n in range(max(m, 1), n_max + 1):
                if n > m:  # P_n^m from P_{n-1}^m and P_{n-2}^m; its θ-derivative by the same recursion
                    ca = (2.0 * n - 1.0) / root[n * n - m * m]
                    cb = root[(n - 1) * (n - 1) - m * m] / root[n * n - m * m]
                    for i in range(k):
                        p_new = ca * cos_t[i] * p1[i] - cb * p2[i]
                        d_new = ca * (cos_t[i] * d1[i] - sin_t[i] * p1[i]) - cb * d2[i]
                        p2[i], d2[i], p1[i], d1[i] = p1[i], d1[i], p_new, d_new
                if n < n_min:
                    continue
                gnm, hnm = g[m, n], h[m, n]
                for i in range(k):
                    w = power[n, i]
                    c = gnm * cos_m[m, i] + hnm * sin_m[m, i]
                    north[i] += w * c * d1[i]  # −B_θ
                    east[i] += w * m * (gnm * sin_m[m, i] - hnm * cos_m[m, i]) * p1[i]  # B_λ · sin θ
                    down[i] -= w * (n + 1) * c * p1[i]  # −B_r
        for i in range(k):
            cp, sp = math.cos(psi[i]), math.sin(psi[i])
            out[start + i, 0] = north[i] * cp - down[i] * sp
            out[start + i, 1] = east[i] / sin_t[i]
            out[start + i, 2] = north[i] * sp + down[i] * cp
