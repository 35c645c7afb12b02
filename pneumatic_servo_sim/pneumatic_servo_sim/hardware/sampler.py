"""
The rig driver's sampling clock: absolute deadlines every period on a steady clock.

Deadlines are absolute (start + k * period), so a late wake-up does not shift the samples
after it. A wake-up a whole period or more after its deadline is an overrun: the deadlines
missed are counted and skipped, never sampled late, and the next sample keeps to the grid.
The jitter of a sample is |t_k - t_(k-1) - period| against the previous one; there is none
for the first sample and for the first after a skip (the interval across a skip is not a
sampling period).

The clock and the sleep are injected (``time.monotonic_ns`` and ``time.sleep`` by default),
so the tests drive a :class:`Sampler` with a fake clock and no waiting.
"""

import collections
import os
import time

#: Latest overruns kept as (previous deadline, woke up, deadlines missed) spans.
OVERRUN_SPANS = 100


class Tick(collections.namedtuple('Tick', 't_ns jitter_ns missed')):
    """
    One sampling instant.

    Attributes:
        t_ns: when the sample is taken (the clock just after waking), ns.
        jitter_ns: its period jitter, ns; None for the first sample and after a skip.
        missed: deadlines skipped just before it (0 when on time).

    """

    __slots__ = ()


class Sampler:
    """
    Wakes every ``period_ns`` on absolute deadlines; counts the deadlines it misses.

    Args:
        period_ns: sampling period, ns (> 0).
        clock: steady clock returning integer ns.
        sleep: sleeps for a float number of seconds.

    Attributes:
        overruns: deadlines missed in total.
        overrun_spans: the latest overruns as (previous deadline, woke up, missed), the
            times in seconds of ``clock``: a bench holds them against an independent probe,
            to tell a stalled host from a slow loop.

    """

    def __init__(self, period_ns, clock=time.monotonic_ns, sleep=time.sleep):
        if int(period_ns) != period_ns or period_ns <= 0:
            raise ValueError(f'period_ns must be a positive integer, got {period_ns!r}')
        self.period_ns = int(period_ns)
        self._clock = clock
        self._sleep = sleep
        self.overruns = 0
        self.overrun_spans = collections.deque(maxlen=OVERRUN_SPANS)
        self._deadline = None
        self._previous = None

    def start(self):
        """Make the first deadline now."""
        self._deadline = self._clock() - self.period_ns  # wait() adds one period
        self._previous = None

    def wait(self):
        """Sleep until the next deadline and return its :class:`Tick`."""
        if self._deadline is None:
            self.start()
        period = self.period_ns
        deadline = self._deadline + period
        now = self._clock()
        if now < deadline:
            self._sleep((deadline - now) * 1e-9)
            now = self._clock()
        late = now - deadline
        missed = 0
        if late >= period:  # whole periods lost: skip them, never send samples late
            missed = late // period
            self.overruns += missed
            # From the previous deadline: whatever delayed this one happened since then.
            self.overrun_spans.append(((deadline - period) * 1e-9, now * 1e-9, missed))
            deadline += missed * period
            self._previous = None
        jitter = None if self._previous is None else abs(now - self._previous - period)
        self._previous = now
        self._deadline = deadline
        return Tick(now, jitter, missed)

    def run(self, sample, stop):
        """
        Call ``sample(tick)`` on every deadline from now until ``stop()`` or it returns True.

        ``stop`` is checked before each wait, so a stop takes effect within one period.
        """
        self.start()
        while not stop():
            if sample(self.wait()):
                return


def set_realtime_priority(priority):
    """
    Run the calling thread under SCHED_FIFO at ``priority`` (0: leave it); None or the error.

    SCHED_FIFO needs CAP_SYS_NICE (or an rtprio limit); without it the thread keeps normal
    scheduling and the refusal is returned for the caller to report.
    """
    if priority <= 0:
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return exc
    return None
