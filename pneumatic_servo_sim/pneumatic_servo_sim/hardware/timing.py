"""
Timing statistics of the rig driver: period jitter and the latency with its parts.

All times are integer nanoseconds on the steady clock (``time.monotonic_ns``). For sample k,
requested at t_k:

- jitter: |t_k - t_(k-1) - period| between consecutive samples (none across a skip);
- latency: t_k to the end of writing the command stamped with sample k's stamp, split into
  read (t_k to the device's reply), publish (reply to the measurement handed to the
  middleware: conversion and encoding), away (published to the command received: the
  reference generator's and controller's hops and the controller's step) and write
  (command received to the command written to the device).

Two views are kept: a window (jitter and latency since the last :meth:`take_window`, for
the periodic diagnostics) and the whole run (the last :data:`STATS_WINDOW` values of each
figure, for :meth:`summary`). A command is paired with its sample by the sample's stamp;
the instants of the latest :data:`PAIRING_DEPTH` samples are kept for that.
"""

import collections
import math

#: Values of each figure kept for the whole-run statistics (16 min at 10 ms).
STATS_WINDOW = 100_000
#: Samples whose instants are kept to pair a command with the sample it answers.
PAIRING_DEPTH = 64


def percentile(values, q):
    """Return the nearest-rank q-th percentile of a sequence, q in 0-100; NaN when empty."""
    if not values:
        return math.nan
    ordered = sorted(values)
    rank = max(1, math.ceil(q / 100.0 * len(ordered)))
    return ordered[rank - 1]


def figures_ms(name, values_ns, quantiles=(50, 99), with_max=True):
    """``{name_pQ_ms: ..., name_max_ms: ...}`` of nanosecond values, in milliseconds."""
    figures = {f'{name}_p{q}_ms': percentile(values_ns, q) * 1e-6 for q in quantiles}
    if with_max:
        figures[f'{name}_max_ms'] = max(values_ns, default=math.nan) * 1e-6
    return figures


class TimingStatistics:
    """
    Jitter and latency of one driver run (see the module docstring).

    The sampling thread calls :meth:`sampled` and :meth:`sample_published`; the thread that
    receives commands calls :meth:`command_written`. Each appends to its own deques, so no
    lock is needed beyond the interpreter's.
    """

    def __init__(self, window=STATS_WINDOW):
        def deque():
            return collections.deque(maxlen=window)
        self.jitter_ns = deque()
        self.latency_ns = deque()
        self.read_ns = deque()
        self.publish_ns = deque()
        self.away_ns = deque()
        self.write_ns = deque()
        self._window_jitter, self._window_latency = [], []
        self._sample_times = collections.OrderedDict()  # stamp_ns -> (t_k, published)

    def sampled(self, jitter_ns):
        """Record one sample's period jitter (None: no previous sample to compare with)."""
        if jitter_ns is not None:
            self._window_jitter.append(jitter_ns)
            self.jitter_ns.append(jitter_ns)

    def sample_published(self, stamp_ns, t_ns, read_ns, published_ns):
        """
        Record a sample: requested at t_ns, read at read_ns, published at published_ns.

        Call it before the measurement goes out: in one process the command answering it
        may arrive before the publish call returns.
        """
        self._sample_times[stamp_ns] = (t_ns, published_ns)
        while len(self._sample_times) > PAIRING_DEPTH:
            self._sample_times.popitem(last=False)
        self.read_ns.append(read_ns - t_ns)
        self.publish_ns.append(published_ns - read_ns)

    def command_written(self, stamp_ns, received_ns, clock):
        """
        Record a command for sample ``stamp_ns`` written now (``clock()``), if paired.

        Returns False for a command whose sample is unknown (not one of the latest
        :data:`PAIRING_DEPTH`, or stamped by another clock).
        """
        times = self._sample_times.get(stamp_ns)
        if times is None:
            return False
        written = clock()
        sampled, published = times
        self._window_latency.append(written - sampled)
        self.latency_ns.append(written - sampled)
        self.write_ns.append(written - received_ns)
        self.away_ns.append(received_ns - published)
        return True

    def take_window(self):
        """``(jitter, latency)`` lists since the last call, ns; starts a new window."""
        jitter, self._window_jitter = self._window_jitter, []
        latency, self._window_latency = self._window_latency, []
        return jitter, latency

    def summary(self):
        """Whole-run figures, ms (the keys of the driver's ``stats`` after its counters)."""
        jitter, latency, write = list(self.jitter_ns), list(self.latency_ns), list(self.write_ns)
        parts = {'read': list(self.read_ns), 'publish': list(self.publish_ns),
                 'away': list(self.away_ns)}
        return {
            'jitter_samples': len(jitter), 'latency_samples': len(latency),
            **figures_ms('jitter', jitter), **figures_ms('latency', latency),
            **figures_ms('write', write, with_max=False),
            **{key: value for name, values in parts.items()
               for key, value in figures_ms(name, values, with_max=False).items()},
        }
