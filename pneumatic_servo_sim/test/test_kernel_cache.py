"""The numba cache of the composed physics kernels is dropped when any of their sources changes."""

import ast
import pathlib

from pneumatic_servo_sim.core import kernel_cache

CORE = pathlib.Path(kernel_cache.__file__).parent


def _fake_tree(tmp_path):
    for name in kernel_cache.KERNEL_SOURCES:
        (tmp_path / name).write_text(f'# {name}\n')
    cache = tmp_path / '__pycache__'
    cache.mkdir()
    return cache


def _cached(cache):
    return sorted(p.name for p in cache.iterdir() if p.suffix in ('.nbi', '.nbc'))


def test_a_changed_source_drops_the_composed_caches_and_only_those(tmp_path):
    cache = _fake_tree(tmp_path)
    kernel_cache.drop_stale_kernel_cache(str(tmp_path))  # first look: stamp written
    for name in ('etdrk4.advance-83.py311.nbi', 'batch.advance_batch-35.py311.1.nbc',
                 'valve.spool_set_point-51.py311.nbi'):
        (cache / name).write_text('')
    kernel_cache.drop_stale_kernel_cache(str(tmp_path))  # unchanged: all kept
    assert len(_cached(cache)) == 3
    (tmp_path / 'friction.py').write_text('# friction.py, edited\n')
    kernel_cache.drop_stale_kernel_cache(str(tmp_path))
    assert _cached(cache) == ['valve.spool_set_point-51.py311.nbi']


def _relative_imports(path):
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 1:
            found.update([node.module] if node.module else [a.name for a in node.names])
    return found


def test_every_compiled_core_module_is_hashed_and_every_composing_one_dropped():
    compiled = {p.stem for p in CORE.glob('*.py') if '@njit' in p.read_text()}
    # A module importing another compiled module's kernels inlines them into its own cache.
    composing = {stem for stem in compiled if _relative_imports(CORE / f'{stem}.py') & compiled}
    assert {f'{stem}.py' for stem in compiled} <= set(kernel_cache.KERNEL_SOURCES)
    assert composing == {'dynamics', 'etdrk4', 'batch'}
    assert composing <= set(kernel_cache.COMPOSING_MODULES)
    assert 'layout.py' in kernel_cache.KERNEL_SOURCES  # its constants are compiled in
