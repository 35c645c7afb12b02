"""
Tracking-accuracy metric of the paper (eq. 31) and the other figures over its window.

Eq. 31 writes RMSE = sqrt(sum_{k=N1..N2} e_k^2 / N) with N = N2 - N1, which sums N + 1
samples but divides by N. Here the window is half-open, [t_start, t_end): it holds exactly
N samples and the figure is a true root mean square. With 10 ms samples and the window
[5, 20) s that is the 1500 samples k = 500..1999. Times within 1e-9 s of a bound count as
on it, so that t = k * dt lands on the intended side despite rounding.

Every figure over the window (the online and batch RMSE, :func:`window_figures`) decides
membership with :func:`in_window` / :func:`window_mask`, one rule.
"""

import math
from typing import NamedTuple

import numpy as np

#: Tolerance on window bounds, s.
TIME_TOLERANCE = 1e-9


def in_window(t, t_start=None, t_end=None):
    """Return True when time ``t`` (s) is inside [t_start, t_end) (None = open end)."""
    if t_start is not None and t < t_start - TIME_TOLERANCE:
        return False
    if t_end is not None and t >= t_end - TIME_TOLERANCE:
        return False
    return True


def window_mask(times, t_start=None, t_end=None):
    """Boolean array: which of ``times`` (s) are inside [t_start, t_end), as :func:`in_window`."""
    times = np.asarray(times, dtype=np.float64)
    mask = np.ones(times.shape, dtype=bool)
    if t_start is not None:
        mask &= ~(times < t_start - TIME_TOLERANCE)
    if t_end is not None:
        mask &= ~(times >= t_end - TIME_TOLERANCE)
    return mask


class RunningRmse:
    """
    Online RMSE over the window [t_start, t_end) (None = open end).

    The sum of squares is accumulated in float64, in the order the samples arrive; batch
    :func:`rmse` uses this class, so both give bit-identical figures for the same samples.
    """

    def __init__(self, t_start=None, t_end=None):
        self.t_start = t_start
        self.t_end = t_end
        self.reset()

    def reset(self):
        """Forget all samples."""
        self.sum_squares = 0.0
        self.count = 0

    def in_window(self, t):
        """Return True when time ``t`` (s) is inside [t_start, t_end)."""
        return in_window(t, self.t_start, self.t_end)

    def add(self, t, error):
        """Add the error ``error`` (m) sampled at ``t`` (s); return True if it was counted."""
        if t is not None and not self.in_window(t):
            return False
        e = float(error)
        self.sum_squares += e * e
        self.count += 1
        return True

    @property
    def value(self):
        """RMSE of the samples so far, m (NaN before the first sample in the window)."""
        if self.count == 0:
            return math.nan
        return math.sqrt(self.sum_squares / self.count)


def rmse(errors, times=None, t_start=None, t_end=None):
    """
    Root mean square of ``errors`` over the window [t_start, t_end) of ``times`` (eq. 31).

    Args:
        errors: tracking errors e_k = y_k - y_m(t_k), m.
        times: sample times t_k, s (same length); required when a bound is given.
        t_start, t_end: window bounds, s (None = from the first / to the last sample).

    Returns:
        RMSE in m.

    Raises:
        ValueError: on mismatched lengths, bounds without times, or an empty window.

    """
    errors = np.asarray(errors, dtype=np.float64).ravel()
    if times is None:
        if t_start is not None or t_end is not None:
            raise ValueError('rmse: t_start/t_end need the sample times')
        times_list = [None] * errors.size
    else:
        times = np.asarray(times, dtype=np.float64).ravel()
        if times.shape != errors.shape:
            raise ValueError(f'rmse: {errors.size} errors but {times.size} times')
        times_list = times.tolist()
    accumulator = RunningRmse(t_start, t_end)
    for t, e in zip(times_list, errors.tolist()):
        accumulator.add(t, e)
    if accumulator.count == 0:
        raise ValueError(f'rmse: no samples in the window [{t_start!r}, {t_end!r}) s')
    return accumulator.value


class WindowFigures(NamedTuple):
    """Figures of one run over the RMSE window (NaN when the window holds no sample)."""

    rmse: float                # eq. 31 of the error, m
    max_error: float           # largest |error|, m
    saturated_fraction: float  # share of the window's steps with the law's output clipped
    du_rms: float              # rms change of the command from one step to the next, V
    samples: int               # steps in the window


def window_figures(times, errors, commands, saturated, t_start=None, t_end=None):
    """
    Return the :class:`WindowFigures` of one run (arrays of one value per step).

    Args:
        times: t_k, s.
        errors: e_k = measured - reference, m.
        commands: the command the valve got at each step, V from its centre.
        saturated: whether the law's output was clipped at each step.
        t_start: start of the window [t_start, t_end), s.
        t_end: its end (excluded), s.

    """
    times = np.asarray(times, dtype=np.float64)
    errors = np.asarray(errors, dtype=np.float64)
    mask = window_mask(times, t_start, t_end)
    count = int(mask.sum())
    if count == 0:
        return WindowFigures(math.nan, math.nan, math.nan, math.nan, 0)
    du = np.diff(np.asarray(commands, dtype=np.float64)[mask])
    return WindowFigures(
        rmse=rmse(errors, times, t_start, t_end),
        max_error=float(np.max(np.abs(errors[mask]))),
        saturated_fraction=float(np.mean(np.asarray(saturated)[mask])),
        du_rms=float(np.sqrt(np.mean(du ** 2))) if count > 1 else math.nan,
        samples=count)
