"""
Progress of long runs and studies on stderr: a tqdm bar on a terminal, plain lines otherwise.

    with Progress(total=2000, desc='sine', unit='step') as bar:
        bar.update_to(k)

On a terminal the bar is tqdm's when tqdm is installed (``pip install tqdm``, rosdep key
``python3-tqdm``); without it, or when stderr is a pipe or a file, one line per tenth of
the total (``sine: 40% (800/2000 step)``), so that a log stays readable. ``enabled`` false
shows nothing. Pure Python; no ROS.
"""

import sys


def _tqdm():
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm


class Progress:
    """Progress towards ``total`` (any unit); a context manager."""

    def __init__(self, total, desc='', unit='it', enabled=True, stream=None):
        self.total = max(0, int(total))
        self.desc = desc
        self.unit = unit
        self.stream = sys.stderr if stream is None else stream
        self.enabled = bool(enabled) and self.total > 0
        self.n = 0
        self._bar = None
        self._next_line = 0
        tqdm = _tqdm()
        isatty = getattr(self.stream, 'isatty', lambda: False)()
        if self.enabled and tqdm is not None and isatty:
            self._bar = tqdm(total=self.total, desc=desc, unit=unit, file=self.stream,
                             leave=False, dynamic_ncols=True)

    def update_to(self, n):
        """Set the progress to ``n`` of the total."""
        n = min(int(n), self.total)
        if not self.enabled or n <= self.n:
            return
        if self._bar is not None:
            self._bar.update(n - self.n)
        elif n >= self._next_line:
            percent = 100 * n // self.total
            print(f'{self.desc}: {percent}% ({n}/{self.total} {self.unit})', file=self.stream,
                  flush=True)
            self._next_line = (percent // 10 + 1) * self.total / 10
        self.n = n

    def update(self, n=1):
        """Add ``n`` to the progress."""
        self.update_to(self.n + n)

    def close(self):
        """End the bar (a terminal's bar is removed; lines already printed stay)."""
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False


def job_callback(progress):
    """Return a ``run_jobs`` progress callback ``(done, total, seconds)`` moving ``progress``."""
    return lambda done, _total, _seconds: progress.update_to(done)
