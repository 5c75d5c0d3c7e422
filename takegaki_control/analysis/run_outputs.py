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

import numpy as np

from takegaki_control.analysis.figures import FigureInfo, write_figures
from takegaki_control.analysis.metrics import (compute_metrics, DEFAULT_TOLERANCE,
                                               evaluate_criteria)
from takegaki_control.analysis.time_series import TimeSeries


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
    metrics = run_metrics(series, scenario, compare_series)
    label = metrics['compare']['label'] if compare_series is not None else 'compare'
    figures = scenario is None or scenario.analysis['figures']
    if figures:
        drawn, compare_drawn, labels, info = figure_inputs(series, metrics, scenario,
                                                           compare_series)
        paths = write_figures(drawn, out_dir, compare_drawn, labels=labels, info=info)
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


def figure_inputs(series, metrics, scenario=None, compare_series=None):
    """What the figures of a run are drawn from: (series, compare, labels, info).

    Args:
        series: ``TimeSeries`` of the run.
        metrics: Its metrics as :func:`write_run_outputs` writes them.
        scenario: The ``Scenario``, or None (info from the series metadata).
        compare_series: ``TimeSeries`` of the comparison run, or None.

    Returns:
        tuple: The series with its hand trace (:func:`with_hand_trace`), the
        comparison's likewise (or None), the legend labels and the ``FigureInfo``.
    """
    label = metrics.get('compare', {}).get('label', 'compare')
    labels = (metrics['scenario']['name'] or 'run', label)
    if scenario is None:
        info = FigureInfo.from_series(series, metrics, DEFAULT_TOLERANCE)
        return series, compare_series, labels, info
    compared = None if compare_series is None else scenario.compared()
    info = FigureInfo.from_scenario(scenario, metrics, compared)
    compare_drawn = None if compare_series is None else with_hand_trace(compare_series,
                                                                        compared)
    return with_hand_trace(series, scenario), compare_drawn, labels, info


def run_metrics(series, scenario=None, compare_series=None):
    """The metrics of ``metrics.json`` without writing anything (figures, series, extras aside).

    ``takegaki run`` and ``takegaki sweep`` both compute a run's metrics and its
    pass/fail here, so a sweep's row is what one ``takegaki run`` of its scenario gives.

    Args:
        series: ``TimeSeries`` of the run.
        scenario: The ``Scenario`` (tolerances, pass criteria, comparison label), or None.
        compare_series: ``TimeSeries`` of the comparison run, or None.

    Returns:
        dict: ``scenario``, ``components``, ``run``, ``compare`` (with a comparison run)
        and ``pass``.
    """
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
    return metrics


def with_hand_trace(series, scenario):
    """``series`` with the hand's X-Y trace and its reference, for the figures.

    Adds ``hand_position`` (from the joint positions; NaN where a bag lost
    the state) where the series lacks it, and ``hand_reference`` (N, 3)
    where the reference maps to the hand without inverse kinematics: a
    joint servo system (the hand at M^-1 y_ref) or Cartesian x, y
    components (z NaN unless given). A circle keeps its ``xy_reference``
    metadata. The saved series is not changed.

    Args:
        series: ``TimeSeries`` of the run (``q`` needed for ``hand_position``).
        scenario: Its ``Scenario`` (model, servo system).

    Returns:
        TimeSeries: ``series`` itself if nothing could be added.
    """
    from takegaki_control.law.servo_config import joint_space_map
    from takegaki_control.task import HandPosition, TaskSpace

    model = scenario.model
    columns = {}
    shapes = {'hand_position': (3,)}
    wanted = [name for name in shapes if name not in series]
    q = series.get('q')
    if (wanted and q is not None and q.ndim == 2 and q.shape[1] == model.dof
            and np.any(np.isfinite(q))):
        # NaN where a bag lost the state: the trace shows a gap there
        kinematics = [model.kinematics(row) if np.all(np.isfinite(row)) else None for row in q]
        for name in wanted:
            columns[name] = np.array([np.full(shapes[name], np.nan) if pose is None
                                      else getattr(pose, name) for pose in kinematics])
    if 'xy_reference' not in series.metadata and 'y_ref' in series:
        servo = scenario.servo
        task = TaskSpace.from_spec(model, servo.system, servo.cylinder_centre)
        y_ref = series['y_ref']
        matrix = joint_space_map(task)
        names = series.component_names
        hand_axes = {name for coordinate in task.coordinates
                     if isinstance(coordinate, HandPosition) for name in coordinate.names}
        if matrix is not None and np.any(np.isfinite(y_ref)):
            q_ref = np.linalg.solve(matrix, y_ref.T).T
            columns['hand_reference'] = np.array(
                [model.kinematics(row).hand_position if np.all(np.isfinite(row))
                 else np.full(3, np.nan) for row in q_ref])
        elif {'x', 'y'} <= hand_axes:
            reference = np.full((len(series), 3), np.nan)
            for k, axis in enumerate('xyz'):
                if axis in hand_axes:
                    reference[:, k] = y_ref[:, names.index(axis)]
            columns['hand_reference'] = reference
    if not columns:
        return series
    merged = {name: series[name] for name in series.columns}
    merged.update(columns)
    return TimeSeries(merged, series.component_names, series.joint_names, series.metadata)
