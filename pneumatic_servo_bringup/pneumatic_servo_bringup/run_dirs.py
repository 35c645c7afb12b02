"""
Run directories: ``runs/<run-id>/``, made once and never written over.

A run id is a plain name (letters, digits, ``.``, ``_``, ``-``; not ``.`` or ``..``; at most
100 characters), so that ``runs/<run-id>`` is a folder right inside ``runs/``: ``../x``,
``/tmp/x`` or ``a/b`` are refused. ``new_run_dir`` creates it and refuses an existing one,
so a reused ``--run-id`` cannot overwrite the params.yaml, summary.json and bags of an
earlier run.
"""

import pathlib
import re

_PLAIN = re.compile(r'[A-Za-z0-9_][A-Za-z0-9._-]{0,99}')


def check_run_id(run_id):
    """Return `run_id` when it is a plain name; raise ValueError saying why it is not."""
    if not isinstance(run_id, str) or not _PLAIN.fullmatch(run_id):
        raise ValueError(f'run id {run_id!r} is not a plain name: use letters, digits, '
                         "'.', '_' and '-' (at most 100, not starting with '.' or '-'), "
                         'so that the run stays inside the runs directory')
    return run_id


def new_run_dir(runs_dir, run_id):
    """Create and return ``runs_dir/run_id``; ValueError / FileExistsError when it may not be."""
    path = pathlib.Path(runs_dir) / check_run_id(run_id)
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        path.mkdir()
    except FileExistsError:
        raise FileExistsError(f'run directory {path} exists already: choose another --run-id '
                              '(a run is never overwritten)') from None
    return path
