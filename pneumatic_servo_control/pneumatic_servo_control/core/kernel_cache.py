"""
Keep numba's on-disk cache of the composed control kernels in step with their sources.

numba's ``cache=True`` keys a compiled function on its own file only, but ``kernels.py``'s
``step_rows`` inlines ``estimator_kernels.py``'s ``estimator_update``: an edit there would
otherwise keep running the old compiled estimator in the batch rows. So a hash of both
sources is kept next to the cache (``__pycache__``, or numba's folder for this file under
``NUMBA_CACHE_DIR``); on a mismatch the cached kernels of ``kernels.py`` are removed before
anything is compiled (``estimator_kernels.py`` calls only its own functions: its cache
cannot go stale). ``kernels.py`` runs :func:`drop_stale_cache` on import. It silently does
nothing where the cache folder is not writable (an installed package, whose sources do not
change). The plant's ``pneumatic_servo_sim.core.kernel_cache`` does the same for the
physics kernels (the cores share no module).
"""

import glob
import hashlib
import os

#: Every source a kernel of kernels.py is compiled from.
COMPOSED_SOURCES = ('kernels.py', 'estimator_kernels.py')


def _cache_dirs(here):
    """Where numba keeps kernels.py's cache: next to it, or under ``NUMBA_CACHE_DIR``."""
    dirs = [os.path.join(here, '__pycache__')]
    try:
        from numba.core import caching, config
        if config.CACHE_DIR:
            source = os.path.join(here, 'kernels.py')
            subpath = caching._CacheLocator.get_suitable_cache_subpath(source)
            dirs.append(os.path.join(config.CACHE_DIR, subpath))
    except (ImportError, AttributeError):  # no numba, or another numba layout
        pass
    return dirs


def drop_stale_cache(here=None):
    """Delete the numba cache of kernels.py when a source it composes changed."""
    here = here or os.path.dirname(os.path.abspath(__file__))
    try:
        digest = hashlib.sha256()
        for name in COMPOSED_SOURCES:
            with open(os.path.join(here, name), 'rb') as stream:
                digest.update(stream.read())
    except OSError:
        return
    for cache_dir in _cache_dirs(here):
        stamp = os.path.join(cache_dir, 'control_kernel_sources.sha256')
        try:
            with open(stamp, encoding='ascii') as stream:
                if stream.read() == digest.hexdigest():
                    continue
        except OSError:
            pass
        try:
            for pattern in ('kernels.*.nbi', 'kernels.*.nbc'):
                for path in glob.glob(os.path.join(cache_dir, pattern)):
                    os.remove(path)
            os.makedirs(cache_dir, exist_ok=True)
            with open(stamp, 'w', encoding='ascii') as stream:
                stream.write(digest.hexdigest())
        except OSError:  # a read-only install: its sources do not change
            pass
