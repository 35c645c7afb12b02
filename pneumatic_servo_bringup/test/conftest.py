"""Make the three package source roots importable when the packages are not installed.

With ``--import-mode=importlib`` pytest imports the folder above ``test/`` as a namespace
package of the same name before this file runs; that placeholder is dropped so that the
next import finds the real package in its source root.
"""

import importlib.util
import os
import sys

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

for _package in ('pneumatic_servo_control', 'pneumatic_servo_sim', 'pneumatic_servo_bringup'):
    _spec = importlib.util.find_spec(_package)
    if _spec is not None and _spec.origin is not None:
        continue  # installed, or already on the path
    _source_root = os.path.join(_ROOT, _package)
    if _source_root not in sys.path:
        sys.path.insert(0, _source_root)
    _module = sys.modules.get(_package)
    if _module is not None and getattr(_module, '__file__', None) is None:
        del sys.modules[_package]
