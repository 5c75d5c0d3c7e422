"""Tests of takegaki sweep: rows reproduce with takegaki run, pool = Dask, Ctrl-C and resume."""

import json
import os
import signal
import subprocess
import sys
import time

from conftest import ROOT
import pytest

from takegaki_control.analysis.metrics import metric_value
from takegaki_control.cli import main
from takegaki_control.errors import ConfigError
from takegaki_control.sweeps import progress, run_sweep, SweepInterrupted, SweepSpec
from takegaki_control.sweeps.dask_executor import DaskExecutor
from takegaki_control.sweeps.executor import SerialExecutor
from takegaki_control.sweeps.process_pool import ProcessPoolExecutor
from takegaki_control.sweeps.results_table import read_rows
import yaml

METRICS = ['*.final_error', '*.max_error', 'lyapunov_max_increase', 'finite']


def _sweep_file(path, count, duration_s, name='small'):
    """A sweep of ``count`` start positions of fig6_2 (theta2), ``duration_s`` each."""
    values = {'name': name, 'base': 'fig6_2.yaml',
              'overrides': {'duration_s': duration_s,
                            'analysis': {'figures': False, 'save_series': False}},
              'pass_criteria': {'*.final_error': {'max': 0.5}},
              'metrics': METRICS,
              'axes': [{'field': 'arm.initial_positions[1]', 'name': 'theta2',
                        'linspace': [-1.0, 1.0, count]}]}
    path.write_text(yaml.safe_dump(values), encoding='utf-8')
    return str(path)


def test_a_row_is_what_takegaki_run_of_its_scenario_file_gives(tmp_path):
    """Re-running a row's scenario with `takegaki run --transport inprocess` gives its metrics."""
    spec = SweepSpec.from_file(_sweep_file(tmp_path / 'sweep.yaml', 2, 0.3))
    outcome = run_sweep(spec, str(tmp_path / 'out'), SerialExecutor(), progress=False)
    rows = read_rows(outcome.table_path)
    assert [row['point'] for row in rows] == [0, 1]
    row = rows[1]
    assert row['theta2'] == 1.0 and row['error'] is None
    run_dir = tmp_path / 'rerun'
    code = main(['run', str(tmp_path / 'out' / row['scenario']), '--transport', 'inprocess',
                 '--out', str(run_dir)])
    metrics = json.loads((run_dir / 'metrics.json').read_text(encoding='utf-8'))
    assert code == (0 if row['passed'] else 1)
    columns = [c for c in rows[0] if '.' in c or c in ('lyapunov_max_increase', 'finite')]
    assert len(columns) == 10
    assert {c: metric_value(metrics, c) for c in columns} == {c: row[c] for c in columns}
    assert metrics['pass']['passed'] == row['passed']


def test_the_process_pool_and_a_dask_local_cluster_give_identical_tables(tmp_path):
    """The same sweep on the pool and on a Dask LocalCluster writes the same results.csv."""
    spec = SweepSpec.from_file(_sweep_file(tmp_path / 'sweep.yaml', 4, 0.3))
    pool = run_sweep(spec, str(tmp_path / 'pool'), ProcessPoolExecutor(2), progress=False)
    dask = run_sweep(spec, str(tmp_path / 'dask'), DaskExecutor('local', 2), progress=False)
    assert dask.summary['executor'] == 'dask' and dask.ran == 4
    with open(pool.table_path, 'rb') as first, open(dask.table_path, 'rb') as second:
        pool_bytes, dask_bytes = first.read(), second.read()
    assert pool_bytes == dask_bytes
    rows = read_rows(pool.table_path)
    assert len(rows) == 4 and all(row['error'] is None for row in rows)
    assert len({row['theta2.final_error'] for row in rows}) == 4     # four different runs


def test_an_out_directory_of_another_sweep_is_refused(tmp_path):
    """A second sweep with other points in the same --out is refused, naming --out."""
    out = str(tmp_path / 'out')
    run_sweep(SweepSpec.from_file(_sweep_file(tmp_path / 'a.yaml', 1, 0.1)), out,
              SerialExecutor(), progress=False)
    with pytest.raises(ConfigError) as error:
        run_sweep(SweepSpec.from_file(_sweep_file(tmp_path / 'b.yaml', 2, 0.1)), out,
                  SerialExecutor(), progress=False)
    assert str(error.value.field) == '--out'


def test_ctrl_c_between_a_rows_write_and_its_count_keeps_the_count_on_disk(
        tmp_path, monkeypatch):
    """The interrupted sweep counts the table's rows, not the progress bar's (one behind).

    Ctrl-C landing after the third row reached the table but before the bar
    counted it (a race the Ctrl-C test above lost once on a fresh clone).
    """
    spec = SweepSpec.from_file(_sweep_file(tmp_path / 'sweep.yaml', 5, 0.1))
    update = progress.Progress.update

    def interrupted_third(self, count=1):
        if self.done == 2:
            raise KeyboardInterrupt
        update(self, count)

    monkeypatch.setattr(progress.Progress, 'update', interrupted_third)
    with pytest.raises(SweepInterrupted) as error:
        run_sweep(spec, str(tmp_path / 'out'), SerialExecutor(), progress=False)
    rows = read_rows(str(tmp_path / 'out' / 'results.csv'))
    assert [row['point'] for row in rows] == [0, 1, 2]
    assert (error.value.kept, error.value.total) == (3, 5)
    assert '3 of 5 rows kept' in str(error.value)


def _rows_on_disk(path):
    if not os.path.isfile(path):
        return 0
    with open(path, encoding='utf-8') as stream:
        return max(0, sum(1 for line in stream if line.endswith('\n')) - 1)


def test_ctrl_c_keeps_the_finished_rows_and_the_next_call_runs_only_the_rest(tmp_path):
    """SIGINT: exit 130 with the rows kept; the rerun runs only the missing points, once each."""
    sweep = _sweep_file(tmp_path / 'sweep.yaml', 24, 1.0)
    out = tmp_path / 'out'
    table = str(out / 'results.csv')
    command = [sys.executable, '-m', 'takegaki_control.cli', 'sweep', sweep, '--out', str(out),
               '--workers', '2', '--quiet']
    environment = dict(os.environ, PYTHONPATH=ROOT, MPLBACKEND='Agg')
    process = subprocess.Popen(command, cwd=ROOT, env=environment, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 600
    while _rows_on_disk(table) < 3 and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    stdout, stderr = process.communicate(timeout=120)
    assert process.returncode == 130, stdout + stderr
    assert 'Traceback' not in stderr, stderr
    kept = read_rows(table)
    assert 3 <= len(kept) < 24, stderr
    assert f'{len(kept)} of 24 rows kept' in stderr
    result = subprocess.run(command, cwd=ROOT, env=environment, capture_output=True, text=True,
                            timeout=900)
    assert result.returncode == 0, result.stdout + result.stderr
    assert f'24 points, {24 - len(kept)} run now' in result.stdout
    summary = json.loads((out / 'summary.json').read_text(encoding='utf-8'))
    assert summary['ran'] == 24 - len(kept)
    rows = read_rows(table)
    assert [row['point'] for row in rows] == list(range(24))        # once each, in order
    by_point = {row['point']: row for row in rows}
    assert all(by_point[row['point']] == row for row in kept)
