# SPDX-License-Identifier: BSD-3-Clause
"""Ride-quality tools for longitudinal profiles, in the spirit of ProVAL.

* :func:`profile_psd`: the displacement power spectral density (Welch's method,
  linear detrend per segment), in m^2 / (cycle/m) against spatial frequency in
  cycles/m, one-sided, so that its integral is the profile's variance. ISO 8608
  classifies roads by this PSD at n0 = 0.1 cycle/m.
* :func:`butterworth`: zero-phase Butterworth low-, high- or band-pass filters
  (the filter is run forward and backward, so the gain at a cut-off wavelength is
  1/2 and no phase shift is introduced).
* :func:`moving_average`: a centred moving average over a base length (NaN where
  the base holds a gap); its complement is the moving-average high-pass.
* :func:`rolling_straightedge`: the deviation at the middle of a straightedge of
  length L (3 m, or 10 ft) whose ends rest on the profile, as a rolling
  straightedge reads it.

All lengths in metres; heights in metres in, metres out.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt, welch

from roadmetry.errors import ConfigError, InputError


def _regular(h):
    h = np.asarray(h, dtype=np.float64)
    if h.ndim != 1 or len(h) < 4:
        raise InputError("a profile needs 4 or more regularly spaced heights")
    return h


def profile_psd(h, dx_m: float, *, segment_m: float = 100.0):
    """Spatial frequency (cycles/m) and one-sided displacement PSD (m^2 per cycle/m).

    Gaps (NaN) are not allowed: pass one valid stretch at a time.

    >>> x = np.arange(0, 1000, 0.25)
    >>> n, g = profile_psd(0.003 * np.sin(2 * np.pi * x / 10.0), 0.25)
    >>> round(float(n[np.argmax(g)]), 3)
    0.1
    """
    h = _regular(h)
    if not np.isfinite(h).all():
        raise InputError("the profile holds NaN: compute the PSD of each valid stretch")
    per = max(8, min(len(h), int(round(segment_m / dx_m))))
    n, g = welch(h, fs=1.0 / dx_m, nperseg=per, detrend="linear", window="hann",
                 scaling="density")
    return n, g


def iso8608_class(n, g, *, n0: float = 0.1) -> tuple[float, str]:
    """Gd(n0) from a least squares fit of Gd(n0) (n/n0)^-2 over 0.011-2.83 cycles/m, and
    the ISO 8608 class (A-H) whose range holds it (class A up to 32e-6 m^3, each class
    a factor 4 above the last)."""
    n = np.asarray(n)
    g = np.asarray(g)
    band = (n >= 0.011) & (n <= 2.83) & (g > 0)
    if band.sum() < 3:
        raise InputError("too few PSD values between 0.011 and 2.83 cycles/m; use a longer "
                         "profile")
    # log Gd(n) = log Gd0 - 2 log(n / n0): the mean of log(G (n/n0)^2)
    gd0 = float(np.exp(np.mean(np.log(g[band] * (n[band] / n0) ** 2))))
    upper = 32e-6 * 4.0 ** np.arange(8)
    k = int(np.searchsorted(upper, gd0))
    return gd0, "ABCDEFGH"[min(k, 7)]


def butterworth(h, dx_m: float, *, kind: str = "low", cutoff_m=None, order: int = 2):
    """Zero-phase Butterworth filter of a profile.

    ``cutoff_m`` is a wavelength (m) for ``low`` (keeps longer waves) and ``high`` (keeps
    shorter ones), and a pair (short, long) for ``band``.
    """
    h = _regular(h)
    nyquist = 0.5 / dx_m
    if kind in ("low", "high"):
        wn = (1.0 / float(cutoff_m)) / nyquist
        btype = "lowpass" if kind == "low" else "highpass"
    elif kind == "band":
        short, long_ = sorted(cutoff_m)
        wn = [(1.0 / long_) / nyquist, (1.0 / short) / nyquist]
        btype = "bandpass"
    else:
        raise ConfigError(f"filter kind {kind!r}: use low, high or band")
    if np.any(np.asarray(wn) >= 1.0) or np.any(np.asarray(wn) <= 0):
        raise ConfigError(f"cut-off {cutoff_m} m must be longer than two samples "
                          f"({2 * dx_m:g} m)")
    sos = butter(order, wn, btype=btype, output="sos")
    return sosfiltfilt(sos, h)


def moving_average(h, dx_m: float, base_m: float):
    """Centred moving average over ``base_m`` (an odd number of samples); NaN near gaps
    and within half a base of the ends."""
    h = _regular(h)
    k = max(1, int(round(base_m / dx_m)))
    k += 1 - k % 2
    valid = np.isfinite(h)
    c = np.concatenate([[0.0], np.cumsum(np.where(valid, h, 0.0))])
    m = np.concatenate([[0], np.cumsum(valid)])
    out = np.full(len(h), np.nan)
    half = k // 2
    i = np.arange(half, len(h) - half)
    full = (m[i + half + 1] - m[i - half]) == k
    out[i[full]] = (c[i[full] + half + 1] - c[i[full] - half]) / k
    return out


def rolling_straightedge(h, dx_m: float, *, length_m: float = 3.0):
    """Deviation (m) at the middle of a straightedge whose ends rest on the profile.

    Positive where the profile rises above the straightedge (a bump), negative under
    it (a dip); NaN within half a length of the ends or of a gap.

    >>> x = np.arange(0, 30, 0.05)
    >>> d = rolling_straightedge(0.002 * np.sin(2 * np.pi * x / 3.0), 0.05, length_m=3.0)
    >>> round(float(np.nanmax(d)), 6)   # at a 3 m wavelength the ends sit opposite: 2 A
    0.004
    """
    h = _regular(h)
    half = int(round(0.5 * length_m / dx_m))
    if half < 1 or 2 * half >= len(h):
        raise ConfigError(f"straightedge {length_m} m does not fit the profile's "
                          f"{(len(h) - 1) * dx_m:g} m at {dx_m:g} m spacing")
    out = np.full(len(h), np.nan)
    mid = h[half:len(h) - half]
    out[half:len(h) - half] = mid - 0.5 * (h[:len(h) - 2 * half] + h[2 * half:])
    return out


def flatness_sigma_mm(h, dx_m: float, *, length_m: float = 3.0, step_m: float = 1.5) -> float:
    """Flatness sigma (mm): the standard deviation of a 3 m profilometer's readings.

    The Japanese flatness measure used by the MCI (Japan Road Association test
    handbook, S028): a 3 m profilometer reads the height of the profile at its middle
    against its two ends, every 1.5 m along the wheel path; sigma is the standard
    deviation of those readings (n - 1 in the denominator). Here the readings come from
    :func:`rolling_straightedge` at ``length_m``, taken every ``step_m``; readings
    across a gap are left out.

    >>> x = np.arange(0, 3000, 0.05)
    >>> # 6 m waves of 1 mm: the ends sit a quarter wave either side and cancel, the
    >>> # readings are the wave itself, sigma its RMS 1/sqrt(2) mm
    >>> round(flatness_sigma_mm(0.001 * np.sin(2 * np.pi * x / 6.0), 0.05), 3)
    0.707
    """
    d = rolling_straightedge(h, dx_m, length_m=length_m)
    every = max(1, int(round(step_m / dx_m)))
    start = int(round(0.5 * length_m / dx_m))
    r = d[start::every]
    r = r[np.isfinite(r)]
    if len(r) < 2:
        raise ConfigError("fewer than 2 profilometer readings; the profile is too short or "
                          "too gappy for a flatness sigma")
    return float(1000.0 * np.std(r, ddof=1))
