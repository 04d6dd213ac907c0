"""Savitzky-Golay smoothing and a zero-lag Butterworth low-pass, in numpy.

These reproduce `scipy.signal.savgol_filter`, `butter` (low-pass, 'ba' output) and `filtfilt`
(default 'pad' method) to rounding error. Importing `scipy.signal` costs about 0.8 s at every command
start (it parses docstrings and pulls in scipy.stats); the project uses only these three pieces of it.

Arrays are computed in float64. Misuse (a window longer than the signal, a signal shorter than the
filter's padding) raises `ValueError` as scipy does: callers check their clip lengths first.
"""
from __future__ import annotations

from math import factorial

import numpy as np

SAVGOL_MODES = ("interp", "mirror", "constant", "nearest", "wrap")
# scipy.ndimage boundary names -> np.pad modes that extend the signal the same way.
_PAD_MODES = {"mirror": "reflect", "constant": "constant", "nearest": "edge", "wrap": "wrap"}


def savgol_coeffs(window_length: int, polyorder: int, deriv: int = 0, delta: float = 1.0) -> np.ndarray:
    """Weights (window_length,) that, dotted with a window of samples, give the fitted polynomial's
    ``deriv``-th derivative at the window's centre (per unit of ``delta``); scipy's ``use='dot'``.
    For an even window the centre lies half a sample before the middle sample."""
    if polyorder >= window_length:
        raise ValueError("polyorder must be less than window_length.")
    if deriv < 0:
        raise ValueError("deriv must be a nonnegative integer.")
    if deriv > polyorder:
        return np.zeros(window_length)
    halflen, rem = divmod(window_length, 2)
    pos = halflen if rem else halflen - 0.5
    # Solved with the sample times reversed and then flipped back, as scipy does, so the weights
    # agree with scipy's to the last bit rather than to the least-squares solver's rounding.
    t = np.arange(-pos, window_length - pos, dtype=float)[::-1]
    vander = t ** np.arange(polyorder + 1, dtype=float).reshape(-1, 1)
    rhs = np.zeros(polyorder + 1)
    rhs[deriv] = factorial(deriv) / delta**deriv
    rcond = np.finfo(float).eps * max(vander.shape)
    return np.linalg.lstsq(vander, rhs, rcond=rcond)[0][::-1].copy()


def _correlate(padded: np.ndarray, weights: np.ndarray, n: int) -> np.ndarray:
    """y[i] = sum_k weights[k] * padded[i + k] along axis 0, summed in scipy.ndimage's order: an odd
    (anti)symmetric kernel adds mirrored sample pairs first. Keeps results within rounding of
    scipy's where the weighted terms nearly cancel (odd derivatives)."""
    w = len(weights)
    half = w // 2
    sign = 0
    if w % 2:
        outer, inner = weights[half + 1:], weights[:half][::-1]
        if np.all(np.abs(outer - inner) <= np.finfo(float).eps):
            sign = 1
        elif np.all(np.abs(outer + inner) <= np.finfo(float).eps):
            sign = -1
    if sign:
        pair = np.add if sign > 0 else np.subtract
        y = padded[half:half + n] * weights[half]
        for k in range(half):
            y += pair(padded[k:k + n], padded[w - 1 - k:w - 1 - k + n]) * weights[k]
        return y
    y = padded[w - 1:w - 1 + n] * weights[w - 1]
    for k in range(w - 1):
        y += padded[k:k + n] * weights[k]
    return y


def _fit_edge(x: np.ndarray, start: int, stop: int, out_start: int, out_stop: int, polyorder: int,
              deriv: int, delta: float, y: np.ndarray) -> None:
    """Fit one polynomial per column to x[start:stop] (axis 0) and write its derivative at samples
    out_start..out_stop into y: at the ends a centred window does not fit, so scipy's 'interp'
    evaluates the end window's own polynomial there."""
    window = x[start:stop].reshape(stop - start, -1)
    coeffs = np.polyfit(np.arange(stop - start, dtype=float), window, polyorder)
    n = coeffs.shape[0]
    if deriv >= n:
        coeffs = np.zeros_like(coeffs[:1])
    elif deriv > 0:
        coeffs = coeffs[:-deriv].copy()
        for k in range(deriv):
            coeffs *= np.arange(n - k - 1, deriv - k - 1, -1, dtype=float).reshape(-1, 1)
    at = np.arange(out_start - start, out_stop - start, dtype=float).reshape(-1, 1)
    values = np.zeros((len(at), coeffs.shape[1]))
    for c in coeffs:
        values = values * at + c
    y[out_start:out_stop] = (values / delta**deriv).reshape((out_stop - out_start,) + x.shape[1:])


def savgol_filter(x: np.ndarray, window_length: int, polyorder: int, deriv: int = 0, delta: float = 1.0,
                  axis: int = -1, mode: str = "interp", cval: float = 0.0) -> np.ndarray:
    """Savitzky-Golay filter of ``x`` along ``axis``: each sample replaced by the ``deriv``-th
    derivative (per ``delta``, e.g. the sample period in s) of the degree-``polyorder`` polynomial
    fitted to the ``window_length`` samples around it. ``mode`` says how the ends are handled, as in
    `scipy.signal.savgol_filter`."""
    if mode not in SAVGOL_MODES:
        raise ValueError(f"mode must be one of {SAVGOL_MODES}, got {mode!r}.")
    coeffs = savgol_coeffs(window_length, polyorder, deriv, delta)
    x = np.moveaxis(np.asarray(x, dtype=float), axis, 0)
    n = x.shape[0]
    if mode == "interp" and window_length > n:
        raise ValueError("If mode is 'interp', window_length must be less than or equal to the size of x.")
    # For an even window scipy's convolution puts the output sample at the earlier middle sample.
    before = (window_length - 1) // 2
    after = window_length - 1 - before
    widths = [(before, after)] + [(0, 0)] * (x.ndim - 1)
    if mode == "interp":
        padded = np.pad(x, widths)
    elif mode == "constant":
        padded = np.pad(x, widths, mode="constant", constant_values=cval)
    else:
        padded = _pad_beyond(x, widths, _PAD_MODES[mode])
    y = _correlate(padded, coeffs, n)
    if mode == "interp":
        half = window_length // 2
        _fit_edge(x, 0, window_length, 0, half, polyorder, deriv, delta, y)
        _fit_edge(x, n - window_length, n, n - half, n, polyorder, deriv, delta, y)
    return np.moveaxis(y, 0, axis)


def _pad_beyond(x: np.ndarray, widths: list[tuple[int, int]], mode: str) -> np.ndarray:
    """np.pad in a reflecting/repeating mode; np.pad already repeats the pattern when the padding
    is longer than the signal, which is what ndimage does for short signals."""
    if x.shape[0] == 1 and mode == "reflect":
        mode = "edge"  # one sample mirrors onto itself
    return np.pad(x, widths, mode=mode)


def butter_lowpass(order: int, cutoff_normalised: float) -> tuple[np.ndarray, np.ndarray]:
    """Digital Butterworth low-pass as transfer-function coefficients (b, a), like
    ``scipy.signal.butter(order, cutoff_normalised)``. ``cutoff_normalised`` is the -3 dB frequency
    as a fraction of the Nyquist frequency, in (0, 1)."""
    if order < 1 or int(order) != order:
        raise ValueError(f"filter order must be a positive integer, got {order!r}.")
    if not 0.0 < cutoff_normalised < 1.0:
        raise ValueError("Digital filter critical frequencies must be 0 < Wn < 1")
    fs = 2.0
    # Pre-warp so the bilinear transform puts the -3 dB point at the asked digital frequency.
    warped = 2.0 * fs * np.tan(np.pi * cutoff_normalised / fs)
    analog_poles = warped * -np.exp(1j * np.pi * np.arange(-order + 1, order, 2, dtype=float) / (2 * order))
    gain = warped**order
    fs2 = 2.0 * fs
    poles = (fs2 + analog_poles) / (fs2 - analog_poles)
    gain = gain * np.real(1.0 / np.prod(fs2 - analog_poles))
    b = gain * np.poly(-np.ones(order))
    a = np.poly(poles)
    return np.real(b).astype(float), np.real(a).astype(float)


def lfilter_zi(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Initial state of the transposed direct-form II filter for the steady-state response to a
    unit step, as ``scipy.signal.lfilter_zi``."""
    b = np.atleast_1d(np.asarray(b, dtype=float))
    a = np.atleast_1d(np.asarray(a, dtype=float))
    while a.shape[0] > 1 and a[0] == 0.0:
        a = a[1:]
    if a.shape[0] < 1 or a[0] == 0.0:
        raise ValueError("There must be at least one nonzero `a` coefficient.")
    if a[0] != 1.0:
        b = b / a[0]
        a = a / a[0]
    n = max(len(a), len(b))
    a = np.concatenate([a, np.zeros(n - len(a))])
    b = np.concatenate([b, np.zeros(n - len(b))])
    companion = np.zeros((n - 1, n - 1))
    companion[0] = -a[1:]
    companion[np.arange(1, n - 1), np.arange(n - 2)] = 1.0
    return np.linalg.solve(np.eye(n - 1) - companion.T, b[1:] - a[1:] * b[0])


def lfilter(b: np.ndarray, a: np.ndarray, x: np.ndarray, zi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """IIR filter along axis 0 of x (T, ...) from state zi (len - 1, ...), in transposed direct
    form II as scipy's lfilter (a[0] == 1 assumed). Returns the output and the final state. The
    loop runs over samples only; every column is filtered at once."""
    n = max(len(a), len(b))
    b = np.concatenate([b, np.zeros(n - len(b))])
    a = np.concatenate([a, np.zeros(n - len(a))])
    tail = (slice(None),) + (None,) * (x.ndim - 1)
    b_mid, a_mid = b[1:-1][tail], a[1:-1][tail]
    z = np.array(zi, dtype=float)
    y = np.empty_like(x)
    for t in range(x.shape[0]):
        xt = x[t]
        yt = z[0] + b[0] * xt
        if n > 2:
            z[:-1] = z[1:] + xt * b_mid - yt * a_mid
        if n > 1:
            z[-1] = xt * b[-1] - yt * a[-1]
        y[t] = yt
    return y, z


def _odd_extension(x: np.ndarray, n: int) -> np.ndarray:
    """x (T, ...) extended by n samples at each end, reflected through the end sample."""
    left = 2 * x[:1] - x[n:0:-1]
    right = 2 * x[-1:] - x[-2:-(n + 2):-1]
    return np.concatenate([left, x, right], axis=0)


def filtfilt(b: np.ndarray, a: np.ndarray, x: np.ndarray, axis: int = 0) -> np.ndarray:
    """Zero-phase filtering of x along ``axis``: forward then backward, each started in the steady
    state of its first sample, after an odd extension of 3 * max(len(a), len(b)) samples at each
    end (scipy.signal.filtfilt's defaults)."""
    b = np.atleast_1d(np.asarray(b, dtype=float))
    a = np.atleast_1d(np.asarray(a, dtype=float))
    if a[0] != 1.0:
        b, a = b / a[0], a / a[0]
    x = np.moveaxis(np.asarray(x, dtype=float), axis, 0)
    edge = 3 * max(len(a), len(b))
    if x.shape[0] <= edge:
        raise ValueError(f"The length of the input vector x must be greater than padlen, which is {edge}.")
    ext = _odd_extension(x, edge)
    zi = lfilter_zi(b, a).reshape((-1,) + (1,) * (x.ndim - 1))
    forward, _ = lfilter(b, a, ext, zi * ext[:1])
    backward, _ = lfilter(b, a, forward[::-1], zi * forward[-1:])
    return np.moveaxis(backward[::-1][edge:-edge], 0, axis)
