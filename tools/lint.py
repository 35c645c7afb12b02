"""Run ament's flake8 and pep257 checks over the package code and summarise the findings.

Usage (from the workspace root, in the workspace environment; ``make lint`` does this):

    python tools/lint.py [--quiet]

Each check runs with ament's own configuration (``ament_flake8``: its ament_flake8.ini with
the plugins ament uses; ``ament_pep257``: the ``ament`` convention), as a package's
``test_flake8.py`` / ``test_pep257.py`` would, over each package's Python package and launch
files; tests and generated files (``GENERATED``) are not checked. The findings are printed
as the tools print them (``--quiet``: the summary only), then one table: findings per
package and tool, and per code. Exits 1 when there is any finding, 2 when a tool fails to run.
"""

import argparse
import collections
import os
import re
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ('pneumatic_servo_control', 'pneumatic_servo_sim', 'pneumatic_servo_bringup')
#: Written by a tool, not by hand (``make tune``): checked by what generates it.
GENERATED = ()
#: pep257 codes added to ament's ignore list: the numpy-style section checks. The project's
#: docstrings use Google-style sections (``Args:``, ``Returns:``, ``Attributes:``), which
#: D406/D407/D413 read as malformed numpy sections; ament's convention has no Google variant.
#: Every other ament check applies as ament configures it.
PEP257_ADD_IGNORE = ('D406', 'D407', 'D413')
#: One finding: ``path:line:col: CODE text`` (flake8), ``path:line in|at ...: CODE: text``
#: (pep257).
FINDING = re.compile(r'^(?P<path>[^\s:]+\.py):(?P<line>\d+)(?::\d+: | .*?: )'
                     r'(?P<code>[A-Z]{1,3}\d{3}):? ')


def package_paths(package):
    """Return the package's code: its Python package and, if present, its launch folder."""
    paths = [os.path.join(package, package)]
    if os.path.isdir(os.path.join(ROOT, package, 'launch')):
        paths.append(os.path.join(package, 'launch'))
    return paths


def run_tool(tool, paths):
    """Run one ament linter; return (its output, [(path, code), ...]) or raise RuntimeError."""
    extra = ['--add-ignore', ','.join(PEP257_ADD_IGNORE)] if tool == 'ament_pep257' else []
    command = [tool, *extra, '--exclude', *GENERATED, '--', *paths]
    try:
        result = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
    except FileNotFoundError as exc:
        raise RuntimeError(f'{tool} not found ({exc}): run make setup, in tools/ros_env.sh')
    output = result.stdout + result.stderr
    findings = [(m['path'], m['code']) for m in map(FINDING.match, output.splitlines()) if m]
    if result.returncode not in (0, 1) or (result.returncode == 1 and not findings):
        raise RuntimeError(f'{" ".join(command)} failed (exit {result.returncode}):\n{output}')
    return output, findings


def summary(counts):
    """Format the table: per package and tool, then per tool and code, with totals."""
    lines = [f'{"package":<26}{"tool":<14}{"findings":>9}']
    for (package, tool), codes in sorted(counts.items()):
        lines.append(f'{package:<26}{tool:<14}{sum(codes.values()):>9}')
    by_code = collections.defaultdict(collections.Counter)
    for (package, tool), codes in counts.items():
        by_code[tool].update(codes)
    for tool, codes in sorted(by_code.items()):
        lines.append(f'{tool}: {sum(codes.values())} findings; by code: '
                     + ', '.join(f'{c} {n}' for c, n in sorted(codes.items())))
    total = sum(sum(codes.values()) for codes in counts.values())
    lines.append(f'lint: {total} findings in total' + ('' if total else ' (clean)'))
    return '\n'.join(lines)


def main(argv=None):
    """Run both linters over every package; print the findings and the summary table."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    parser.add_argument('--quiet', action='store_true', help='print the summary only')
    args = parser.parse_args(argv)
    counts = {}
    for package in PACKAGES:
        for tool in ('ament_flake8', 'ament_pep257'):
            try:
                output, findings = run_tool(tool, package_paths(package))
            except RuntimeError as exc:
                print(exc, file=sys.stderr)
                return 2
            if findings and not args.quiet:
                print(f'==== {tool} {package}\n' + '\n'.join(
                    line for line in output.splitlines() if FINDING.match(line)))
            counts[(package, tool)] = collections.Counter(code for _, code in findings)
    print(summary(counts))
    return 1 if any(sum(c.values()) for c in counts.values()) else 0


if __name__ == '__main__':
    sys.exit(main())
