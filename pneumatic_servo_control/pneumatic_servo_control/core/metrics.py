"""Tracking-accuracy metric of the paper (eq. 31).

Eq. 31 writes RMSE = sqrt(sum_{k=N1..N2} e_k^2 / N) with N = N2 - N1, which sums N + 1
samples but divides by N. Here the window is half-open, [t_start, t_end): it holds exactly
N samples and the figure is a true root mean square. With 10 ms samples and the window
[5, 20) s that is the 1500 samples k = 500..1999. Times within 1e-9 s of a bound count as
on it, so that t = k * dt lands on the intended side despite rounding.
"""

import math

import numpy as np

#: Tolerance on window bounds, s.
TIME_TOLERANCE = 1e-9


class RunningRmse:
    """Online RMSE over the window [t_start, t_end) (None = open end).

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
        if self.t_start is not None and t < self.t_start - TIME_TOLERANCE:
            return False
        if self.t_end is not None and t >= self.t_end - TIME_TOLERANCE:
            return False
        return True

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
    """Root mean square of ``errors`` over the window [t_start, t_end) of ``times`` (eq. 31).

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
