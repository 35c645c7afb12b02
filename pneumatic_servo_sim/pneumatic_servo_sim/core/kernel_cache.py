"""
Keep numba's on-disk cache of the composed physics kernels in step with their sources.

numba's ``cache=True`` keys a compiled function on its own file only, but the kernels
compose across files: ``dynamics.py`` inlines valve.py, cylinder.py and friction.py (and
the constants of layout.py), ``etdrk4.py`` inlines dynamics.py, ``batch.py`` inlines
etdrk4.py. An edit to one of those would otherwise keep running the old compiled physics.
So a hash of all their sources is kept next to the cache; on a mismatch the cache files
of the composing modules are removed before anything is compiled. (valve.py, cylinder.py
and friction.py call only their own functions, so their caches cannot go stale.)

Importing this module does the check, once per process; ``dynamics.py`` imports it, so it
runs before any composed kernel is first called. It silently does nothing where the cache
folder is not writable (an installed package, whose sources do not change).
"""

import glob
import hashlib
import os

#: Every source a composed kernel is compiled from.
KERNEL_SOURCES = ('valve.py', 'cylinder.py', 'friction.py', 'layout.py', 'dynamics.py',
                  'etdrk4.py', 'batch.py')
#: Modules whose cached kernels inline another module's (``plant``: kernels it held before
#: they moved to dynamics.py and etdrk4.py).
COMPOSING_MODULES = ('dynamics', 'etdrk4', 'batch', 'plant')
STAMP_NAME = 'physics_kernel_sources.sha256'


def drop_stale_kernel_cache(here=None):
    """Delete the composing modules' numba cache when any kernel source changed."""
    here = here or os.path.dirname(os.path.abspath(__file__))
    cache_dir = os.path.join(here, '__pycache__')
    try:
        digest = hashlib.sha256()
        for name in KERNEL_SOURCES:
            with open(os.path.join(here, name), 'rb') as stream:
                digest.update(stream.read())
        stamp = os.path.join(cache_dir, STAMP_NAME)
        try:
            with open(stamp, encoding='ascii') as stream:
                if stream.read() == digest.hexdigest():
                    return
        except OSError:
            pass
        for module in COMPOSING_MODULES:
            for pattern in (f'{module}.*.nbi', f'{module}.*.nbc'):
                for path in glob.glob(os.path.join(cache_dir, pattern)):
                    os.remove(path)
        os.makedirs(cache_dir, exist_ok=True)
        with open(stamp, 'w', encoding='ascii') as stream:
            stream.write(digest.hexdigest())
    except OSError:
        pass


drop_stale_kernel_cache()
