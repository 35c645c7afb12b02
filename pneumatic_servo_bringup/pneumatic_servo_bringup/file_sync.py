"""
fsync of one open file in a thread of its own.

A flush of the bag writer hands its chunk to the kernel in one write (a SIGKILL then loses
nothing of it) and asks this thread to sync the file to the disk (a power cut then loses at
most the flushes not yet synced): the loop that flushes never waits for the disk, which
takes some ms per fsync here. An error of fsync is kept in ``error`` for the writer to raise.
"""

import os
import threading


class BackgroundSync:
    """fsync of one file in a thread of its own, so that a flush costs the loop no disk wait."""

    def __init__(self, fd):
        self.fd = fd
        self.error = None
        self._wanted = threading.Event()
        self._stop = False
        self._thread = threading.Thread(target=self._run, name='bag-fsync', daemon=True)
        self._thread.start()

    def _run(self):
        while True:
            self._wanted.wait()
            self._wanted.clear()
            if self._stop:
                return
            try:
                os.fsync(self.fd)
            except OSError as exc:
                self.error = exc

    def request(self):
        """Sync the file soon (what was written before this call)."""
        self._wanted.set()

    def stop(self):
        """End the thread (the caller syncs the file itself at close)."""
        self._stop = True
        self._wanted.set()
        self._thread.join()
