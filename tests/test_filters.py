"""solvers.filters against scipy.signal (kept installed for this), on random signals of several
shapes, windows, orders and derivatives, down to the shortest signals the callers let through; and
the properties the pipeline relies on, checked without scipy."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as ss

from solvers.filters import SAVGOL_MODES, butter_lowpass, filtfilt, lfilter_zi, savgol_coeffs, savgol_filter

ROOT = Path(__file__).resolve().parents[1]
RTOL, ATOL = 1e-9, 1e-12


def _signal(shape: tuple[int, ...], seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(scale=0.3, size=shape)


@pytest.mark.parametrize("shape,axis", [((40,), 0), ((40, 3), 0), ((3, 40), -1), ((40, 2, 3), 0), ((2, 40, 3), 1)])
@pytest.mark.parametrize("window", [5, 7, 11, 15, 31])
@pytest.mark.parametrize("polyorder", [2, 3, 4])
def test_savgol_interp_matches_scipy(shape: tuple[int, ...], axis: int, window: int, polyorder: int) -> None:
    x = _signal(shape, window * 10 + polyorder)
    for deriv in range(polyorder + 2):
        for delta in (1.0, 0.01):
            expected = ss.savgol_filter(x, window, polyorder, deriv=deriv, delta=delta, axis=axis)
            got = savgol_filter(x, window, polyorder, deriv=deriv, delta=delta, axis=axis)
            assert got.shape == x.shape
            np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL,
                                       err_msg=f"deriv={deriv} delta={delta}")


@pytest.mark.parametrize("n", [5, 6, 7, 8, 9])
def test_savgol_interp_on_signals_as_short_as_the_window(n: int) -> None:
    """pelvis.smooth and human_model._sg shrink the window to the clip: window == length and the
    smallest window above the polynomial order both occur."""
    x = _signal((n, 3), n)
    for window in range(3, n + 1):
        for polyorder in range(min(window, 5)):
            for deriv in range(3):
                expected = ss.savgol_filter(x, window, polyorder, deriv=deriv, delta=1 / 120, axis=0)
                got = savgol_filter(x, window, polyorder, deriv=deriv, delta=1 / 120, axis=0)
                np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL,
                                           err_msg=f"window={window} polyorder={polyorder} deriv={deriv}")


@pytest.mark.parametrize("mode", SAVGOL_MODES)
@pytest.mark.parametrize("window", [4, 5, 6, 9])
def test_savgol_other_modes_and_even_windows_match_scipy(mode: str, window: int) -> None:
    for n in (2, 7, 30):
        if mode == "interp" and window > n:
            continue
        x = _signal((n, 2), n + window)
        for deriv in range(3):
            expected = ss.savgol_filter(x, window, 3, deriv=deriv, axis=0, mode=mode, cval=0.5)
            got = savgol_filter(x, window, 3, deriv=deriv, axis=0, mode=mode, cval=0.5)
            np.testing.assert_allclose(got, expected, rtol=RTOL, atol=ATOL, err_msg=f"n={n} deriv={deriv}")


def test_savgol_coeffs_match_scipy() -> None:
    for window in (3, 4, 5, 8, 11, 21):
        for polyorder in range(min(window, 6)):
            for deriv in range(polyorder + 2):
                np.testing.assert_allclose(
                    savgol_coeffs(window, polyorder, deriv, delta=0.5),
                    ss.savgol_coeffs(window, polyorder, deriv=deriv, delta=0.5, use="dot"), rtol=RTOL, atol=ATOL)


def test_savgol_differentiates_a_cubic_exactly() -> None:
    rate_hz = 100.0
    t = np.arange(50) / rate_hz
    x = 2.0 - 3.0 * t + 4.0 * t**2 + 5.0 * t**3
    np.testing.assert_allclose(savgol_filter(x, 11, 3, deriv=0, delta=1 / rate_hz), x, atol=1e-9)
    np.testing.assert_allclose(savgol_filter(x, 11, 3, deriv=1, delta=1 / rate_hz), -3 + 8 * t + 15 * t**2, atol=1e-7)
    np.testing.assert_allclose(savgol_filter(x, 11, 3, deriv=2, delta=1 / rate_hz), 8 + 30 * t, atol=1e-5)


def test_savgol_refuses_what_scipy_refuses() -> None:
    x = np.zeros(6)
    with pytest.raises(ValueError, match="window_length"):
        savgol_filter(x, 7, 3)  # interp needs the whole window inside the signal
    with pytest.raises(ValueError, match="polyorder"):
        savgol_filter(x, 5, 5)
    with pytest.raises(ValueError, match="mode"):
        savgol_filter(x, 5, 3, mode="reflect")


@pytest.mark.parametrize("order", [1, 2, 3, 4, 5, 6, 8])
@pytest.mark.parametrize("cutoff", [0.02, 0.05, 0.12, 0.3, 0.6, 0.95])
def test_butter_lowpass_matches_scipy(order: int, cutoff: float) -> None:
    b, a = butter_lowpass(order, cutoff)
    b_ref, a_ref = ss.butter(order, cutoff)
    np.testing.assert_allclose(b, b_ref, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(a, a_ref, rtol=RTOL, atol=ATOL)
    np.testing.assert_allclose(lfilter_zi(b, a), ss.lfilter_zi(b_ref, a_ref), rtol=RTOL, atol=ATOL)


def test_butter_lowpass_has_unit_gain_at_dc_and_half_power_at_the_cutoff() -> None:
    b, a = butter_lowpass(4, 0.2)
    assert np.sum(b) / np.sum(a) == pytest.approx(1.0, abs=1e-12)
    z = np.exp(1j * np.pi * 0.2)
    gain = np.polyval(b, z) / np.polyval(a, z)
    assert abs(gain) ** 2 == pytest.approx(0.5, abs=1e-9)


@pytest.mark.parametrize("bad", [0.0, 1.0, -0.1, 1.5])
def test_butter_lowpass_refuses_a_cutoff_outside_nyquist(bad: float) -> None:
    with pytest.raises(ValueError, match="0 < Wn < 1"):
        butter_lowpass(4, bad)


@pytest.mark.parametrize("shape,axis", [((80,), 0), ((80, 3), 0), ((3, 80), 1), ((80, 39, 3), 0), ((2, 80, 3), -2)])
@pytest.mark.parametrize("order,cutoff", [(4, 6.0 / 50.0), (4, 6.0 / 60.0), (2, 0.3), (1, 0.5), (6, 0.05)])
def test_filtfilt_matches_scipy(shape: tuple[int, ...], axis: int, order: int, cutoff: float) -> None:
    b, a = ss.butter(order, cutoff)
    x = _signal(shape, order * 100 + len(shape))
    np.testing.assert_allclose(filtfilt(b, a, x, axis=axis), ss.filtfilt(b, a, x, axis=axis), rtol=RTOL, atol=ATOL)


@pytest.mark.parametrize("order", [1, 2, 4])
def test_filtfilt_on_the_shortest_signal_it_accepts(order: int) -> None:
    """lowpass_markers filters clips from 16 frames on: one more than the 4th-order padding of 15."""
    b, a = butter_lowpass(order, 0.2)
    n = 3 * (order + 1) + 1
    x = _signal((n, 3), n)
    np.testing.assert_allclose(filtfilt(b, a, x), ss.filtfilt(b, a, x, axis=0), rtol=RTOL, atol=ATOL)
    with pytest.raises(ValueError, match="padlen"):
        filtfilt(b, a, x[:-1])


def test_filtfilt_with_unnormalised_denominator_matches_scipy() -> None:
    b, a = ss.butter(3, 0.2)
    x = _signal((50, 2), 7)
    np.testing.assert_allclose(filtfilt(2.5 * b, 2.5 * a, x), ss.filtfilt(2.5 * b, 2.5 * a, x, axis=0),
                               rtol=RTOL, atol=ATOL)


def test_filtfilt_keeps_constants_and_has_no_lag() -> None:
    rate_hz = 100.0
    b, a = butter_lowpass(4, 6.0 / (0.5 * rate_hz))
    np.testing.assert_allclose(filtfilt(b, a, np.full(60, 0.45)), 0.45, atol=1e-12)
    t = np.arange(400) / rate_hz
    slow = np.sin(2 * np.pi * 0.5 * t)
    fast = 0.2 * np.sin(2 * np.pi * 30.0 * t)
    out = filtfilt(b, a, slow + fast)
    # Zero phase: the 0.5 Hz wave comes back in place (a one-pass filter would delay it ~0.1 s).
    assert np.max(np.abs(out - slow)[50:-50]) < 2e-3


def test_retarget_path_does_not_import_scipy_signal() -> None:
    code = ("import sys, solvers.retarget.retargeter, solvers.human.events, solvers.human.segment_model; "
            "print(','.join(m for m in ('scipy.signal', 'scipy.optimize', 'scipy.spatial') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""
