"""
One-line "install X" messages for the optional Python modules the bringup's tools use.

    except ModuleNotFoundError as exc:
        print(f'run_experiment: {dependencies.describe(exc)}', file=sys.stderr)

Each module with its pip name and its rosdep key (as the manifests declare it; a test checks
that they agree). Pure Python.
"""

#: Import name -> (pip name, rosdep key, what needs it).
INSTALL = {
    'numba': ('numba', 'python3-numba', 'the nonlinear plant'),
    'rosbags': ('rosbags', 'python3-rosbags-pip', 'recording and reading bags'),
    'mcap': ('mcap', 'mcap-ros2-support', 'reading bags'),
    'ruamel': ('ruamel.yaml', 'python3-ruamel.yaml', "a bag's metadata.yaml"),
    'matplotlib': ('matplotlib', 'python3-matplotlib', 'plots'),
    'scipy': ('scipy', 'python3-scipy', 'the tuning and the references'),
    'yaml': ('pyyaml', 'python3-yaml', 'parameter files'),
    'serial': ('pyserial', 'python3-serial', "the rig driver's serial backend"),
    'tqdm': ('tqdm', 'python3-tqdm', 'progress bars'),
}


def describe(exc):
    """Return one line for an exception: how to install a missing module, else its text."""
    name = getattr(exc, 'name', None) if isinstance(exc, ModuleNotFoundError) else None
    top = (name or '').split('.')[0]
    if top in INSTALL:
        pip, key, what = INSTALL[top]
        return (f'{what} needs the Python module {top!r}: install it (pip install {pip}, or '
                f'the rosdep key {key})')
    if name:
        return f'the Python module {name!r} is missing ({exc})'
    return str(exc)
