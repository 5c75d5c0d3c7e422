"""One point of a sweep: the in-process run of ``takegaki run`` and the row it gives.

:func:`run_point` is what every executor calls (the serial loop, a process
pool worker, a Dask worker): it reads the point's scenario mapping with
``Scenario.from_dict``, runs it (and its ``compare`` run) with the in-process
runner and computes the metrics and the pass/fail exactly as ``takegaki run``
does (``analysis.run_outputs.run_metrics``). A point that cannot run (a
numerical failure, a non-finite state PyBullet refuses) gives a row with its
``error`` and ``passed`` false instead of stopping the sweep.
"""

import os

from takegaki_control.analysis.metrics import metric_value
from takegaki_control.analysis.run_outputs import run_metrics
from takegaki_control.runners.inprocess_runner import run_with_comparison
from takegaki_control.runners.scenario import Scenario


def run_point(task, metric_columns, seed):
    """Run one point and return its row.

    Args:
        task: ``{point, sample, scenario, scenario_path, scenario_file, columns}`` of
            ``point_scenarios``.
        metric_columns: Metric keys to keep (expanded, no '*').
        seed: The sweep's seed (the ``seed`` column).

    Returns:
        dict: Column -> value (numbers, strings, booleans or None).
    """
    row = {'point': task['point'], 'sample': task['sample'], 'seed': seed}
    row.update(task['columns'])
    values = dict.fromkeys(metric_columns)
    passed, error = False, ''
    try:
        scenario = Scenario.from_dict(task['scenario'],
                                      base_dir=os.path.dirname(task['scenario_path']),
                                      source_path=task['scenario_path'])
        result, compare = run_with_comparison(scenario)
        metrics = run_metrics(result.series, scenario,
                              None if compare is None else compare.series)
        values = {key: metric_value(metrics, key) for key in metric_columns}
        passed = bool(metrics['pass']['passed'])
    except Exception as failure:  # noqa: B902 - one point's failure is its row, not the sweep's
        error = f'{type(failure).__name__}: {failure}'
    row.update(values)
    row.update({'passed': passed, 'error': error, 'scenario': task['scenario_file']})
    return row
