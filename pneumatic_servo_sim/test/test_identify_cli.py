"""The identification command: recorded data in a CSV file, and its errors."""

import numpy as np
import pytest

from pneumatic_servo_sim.core import LinearPlant
from pneumatic_servo_sim.core.identification import run_identification_experiment
from pneumatic_servo_sim.identify import main


def test_recovers_the_linear_plant_from_a_csv_record(tmp_path, capsys):
    record = run_identification_experiment(LinearPlant(seed=2), duration=20.0, seed=2)
    path = tmp_path / 'run.csv'
    np.savetxt(path, np.column_stack([record.t, record.u, record.y]), delimiter=',',
               header='t,u,y')
    assert main(['--csv', str(path)]) == 0
    out = capsys.readouterr().out
    fitted = {line.split(':')[0].strip(): float(line.split(':')[1])
              for line in out.splitlines() if line.strip().startswith('model.')}
    assert abs(fitted['model.a2'] / -1217.0 - 1.0) < 0.02
    assert abs(fitted['model.g'] / 1458.0 - 1.0) < 0.02
    assert 'model.g:' in out and 'ref. [16]' in out


def test_unreadable_csv_is_reported_with_its_name(tmp_path):
    path = tmp_path / 'bad.csv'
    path.write_text('t,u\n1,2\n')
    with pytest.raises(SystemExit, match='bad.csv'):
        main(['--csv', str(path)])
