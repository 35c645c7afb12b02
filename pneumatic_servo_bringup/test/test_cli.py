"""The command lines: every option described, files checked first, progress, Ctrl-C."""

import argparse
import json
import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest

from pneumatic_servo_bringup import compare, experiment, identify, rig, tune  # noqa: I100
from pneumatic_servo_bringup.progress import Progress
from pneumatic_servo_sim import identify as plant_identify


class _Parser(Exception):
    pass


def _parser_of(main, monkeypatch):
    """The argparse parser a ``main`` builds (its parse_args is stopped before it runs)."""
    def grab(self, *args, **kwargs):
        raise _Parser(self)

    monkeypatch.setattr(argparse.ArgumentParser, 'parse_args', grab)
    with pytest.raises(_Parser) as info:
        main([])
    return info.value.args[0]


@pytest.mark.parametrize('main', [experiment.main, rig.main, compare.main, tune.main,
                                  identify.main, plant_identify.main],
                         ids=['experiment', 'rig', 'compare', 'tune', 'identify',
                              'identify_plant'])
def test_every_option_is_described(main, monkeypatch):
    parser = _parser_of(main, monkeypatch)
    options = [action for action in parser._actions
               if not isinstance(action, argparse._HelpAction)]
    assert options
    undescribed = [action.option_strings or action.dest for action in options
                   if not (action.help or '').strip()]
    assert not undescribed, f'options without help: {undescribed}'


def test_a_missing_parameter_file_is_refused_before_anything_starts(tmp_path, capsys):
    with pytest.raises(SystemExit) as info:
        experiment.main(['--config', str(tmp_path / 'nowhere.yaml'), '--runs-dir',
                         str(tmp_path / 'runs')])
    assert info.value.code == 2
    assert 'nowhere.yaml' in capsys.readouterr().err
    assert not (tmp_path / 'runs').exists()
    with pytest.raises(SystemExit):
        rig.main(['--params-file', str(tmp_path / 'nowhere.yaml')])


def test_progress_is_plain_lines_when_piped():
    class Pipe:
        def __init__(self):
            self.lines = []

        def write(self, text):
            self.lines.append(text)

        def flush(self):
            pass

        def isatty(self):
            return False

    pipe = Pipe()
    with Progress(2000, desc='sine', unit='step', stream=pipe) as bar:
        for k in range(0, 2001, 50):
            bar.update_to(k)
    text = ''.join(pipe.lines)
    assert '\r' not in text
    lines = text.splitlines()
    assert lines[0] == 'sine: 2% (50/2000 step)' and lines[-1] == 'sine: 100% (2000/2000 step)'
    assert 10 <= len(lines) <= 12  # about one per tenth
    silent = Pipe()
    with Progress(10, stream=silent, enabled=False) as bar:
        bar.update_to(10)
    assert silent.lines == []


def test_identify_reads_a_bag_and_names_a_bad_one(tmp_path, capfd):
    from pneumatic_servo_bringup.config import experiment_parameters
    from pneumatic_servo_bringup.experiment import run_composed_recorded
    from pneumatic_servo_control.ros.testing import unique_domain_id
    with pytest.raises(SystemExit, match='nowhere'):
        identify.load_bag(tmp_path / 'nowhere')
    bag = tmp_path / 'bag'
    result, _ = run_composed_recorded(experiment_parameters('sine', duration=6.0), bag,
                                      domain_id=unique_domain_id())
    t, u, y = identify.load_bag(bag)
    assert len(t) == result['steps'] and t[0] == 0.0
    assert abs(t[1] - 0.01) < 1e-9 and 0.0 < y.min() < y.max() < 0.45
    capfd.readouterr()
    assert identify.main(['--bag', str(bag)]) == 0
    out = capfd.readouterr().out
    assert f'identified from {bag}' in out and 'model.g:' in out


@pytest.mark.skipif(sys.platform == 'win32', reason='POSIX signals')
def test_ctrl_c_stops_the_run_and_still_writes_the_summary(tmp_path):
    from pneumatic_servo_control.ros.testing import unique_domain_id
    runs = tmp_path / 'runs'
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    proc = subprocess.Popen(
        [sys.executable, '-m', 'pneumatic_servo_bringup.experiment', '--signals', 'sine',
         's_curve', '--duration', '600', '--no-record', '--run-id', 'interrupted',
         '--runs-dir', str(runs), '--domain-id', str(unique_domain_id())],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        # The run is under way once its first progress line is out (5 % of 600 s).
        deadline = time.monotonic() + 300
        seen = []
        while time.monotonic() < deadline:
            line = proc.stderr.readline()
            if not line:
                break
            seen.append(line)
            if line.startswith('sine: '):
                break
        assert any(line.startswith('sine: ') for line in seen), ''.join(seen)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    err = ''.join(seen) + err
    assert proc.returncode == 130, err
    assert 'Traceback' not in err and 'FATAL' not in err, err
    assert 'interrupted' in err
    summary = json.loads((runs / 'interrupted' / 'summary.json').read_text())
    assert summary['signals'] == {'sine': {'error': 'interrupted'}}
    assert pathlib.Path(runs / 'interrupted' / 'sine' / 'params.yaml').is_file()
