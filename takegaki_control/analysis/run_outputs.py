"""Write a run's outputs: ``metrics.json``, the figures and the series itself.

Used by the in-process runner and meant for the bag replay too: both turn
their run into a ``TimeSeries`` and call :func:`write_run_outputs`.

``metrics.json``::

    {"scenario": {"name", "description", "source_path"},
     "components": {<name>: {rms_error, max_error, final_error, settling_time_s, overshoot}},
     "run": {duration_s, effort_saturation_fraction, lyapunov_max_increase,
             cycle: {p50_s, p99_s, max_s}, missed_cycles, max_abs_torque_nm, finite,
             adaptive_change: {K1|K2|K3|k: {absolute, relative}}},
     "compare": {"label", "components", "run"}            (with a comparison run)
     "pass": {"passed", "criteria": {<key>: {value, max?, min?, passed}}},
     "figures": [file names], "series": "series.npz", ...extra}
"""

import json
import os

from takegaki_control.analysis.figures import write_figures
from takegaki_control.analysis.metrics import compute_metrics, evaluate_criteria


def write_run_outputs(series, out_dir, scenario=None, compare_series=None, extra=None):
    """Compute metrics and criteria, write ``metrics.json``, figures and ``series.npz``.

    Args:
        series: ``TimeSeries`` of the run.
        out_dir: Output directory (created if missing).
        scenario: The ``Scenario`` (tolerances, pass criteria, comparison label,
            whether to draw figures and save the series), or None for defaults
            (no criteria, figures and series written).
        compare_series: ``TimeSeries`` of the comparison run, or None.
        extra: Mapping merged into the top level of ``metrics.json``.

    Returns:
        dict: The metrics as written.
    """
    os.makedirs(out_dir, exist_ok=True)
    tolerance = 1e-3 if scenario is None else scenario.analysis['tolerance']
    metrics = {'scenario': {
        'name': series.metadata.get('scenario') if scenario is None else scenario.name,
        'description': series.metadata.get('description', '') if scenario is None
        else scenario.description,
        'source_path': None if scenario is None else scenario.source_path}}
    metrics.update(compute_metrics(series, tolerance))
    label = 'compare'
    if compare_series is not None:
        if scenario is not None and scenario.compare_label:
            label = scenario.compare_label
        metrics['compare'] = dict(label=label, **compute_metrics(compare_series, tolerance))
    criteria = {} if scenario is None else dict(scenario.pass_criteria)
    if compare_series is not None and scenario is not None:
        # The comparison run's own criteria, on its metrics.
        for key, bounds in scenario.compared().pass_criteria.items():
            criteria.setdefault(f'compare.{key}', bounds)
    metrics['pass'] = evaluate_criteria(metrics, criteria, series.component_names)
    figures = scenario is None or scenario.analysis['figures']
    if figures:
        paths = write_figures(series, out_dir, compare_series,
                              labels=(metrics['scenario']['name'] or 'run', label))
        metrics['figures'] = [os.path.basename(path) for path in paths]
    if scenario is None or scenario.analysis['save_series']:
        series.save(os.path.join(out_dir, 'series.npz'))
        metrics['series'] = 'series.npz'
        if compare_series is not None:
            compare_series.save(os.path.join(out_dir, f'series_{label}.npz'))
            metrics['compare']['series'] = f'series_{label}.npz'
    if extra:
        metrics.update(extra)
    with open(os.path.join(out_dir, 'metrics.json'), 'w', encoding='utf-8') as stream:
        json.dump(metrics, stream, indent=2, allow_nan=False)
        stream.write('\n')
    return metrics
