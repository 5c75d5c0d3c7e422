"""Robustness: the distribution of the errors over sampled payloads and model errors.

For a sweep of samples (payload mass and position, the plant's link masses)
times a choice axis (the law: fixed gains, adaptive), each metric column is
summarised per group (median, 90th percentile, max, the fraction that
passed) and drawn as one histogram per group. Settings: ``group`` (the
choice axis column), ``metrics`` (columns to draw), ``scatter`` (optional: a
sampled column to plot the first metric against).
"""

import os

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.validation import mapping, string

KEYS = ('kind', 'group', 'metrics', 'scatter')
FIGURE = 'robustness.png'


def analyse_robustness(spec, out_dir, rows):
    """Per-group statistics of each metric and the distributions' figure."""
    from takegaki_control.sweeps.figures import robustness_figure

    settings = mapping('analysis', spec.analysis, KEYS)
    group = string('analysis.group', settings.get('group'), non_empty=True)
    if group not in rows[0]:
        raise ConfigError('analysis.group', group, f'not a column; columns: {list(rows[0])}')
    metrics = settings.get('metrics')
    if not isinstance(metrics, list) or not metrics or any(m not in rows[0] for m in metrics):
        raise ConfigError('analysis.metrics', metrics,
                          f'a list of table columns; columns: {list(rows[0])}')
    scatter = settings.get('scatter')
    if scatter is not None and scatter not in rows[0]:
        raise ConfigError('analysis.scatter', scatter, 'not a column of the table')
    groups = list(dict.fromkeys(row[group] for row in rows))
    data = {}
    statistics = {}
    for label in groups:
        members = [row for row in rows if row[group] == label]
        statistics[str(label)] = {'runs': len(members),
                                  'passed_fraction': float(np.mean([bool(r['passed'])
                                                                    for r in members]))}
        for metric in metrics:
            values = np.array([np.nan if r[metric] is None else float(r[metric])
                               for r in members])
            data[(label, metric)] = values
            finite = values[np.isfinite(values)]
            statistics[str(label)][metric] = (
                {'median': float(np.median(finite)), 'p90': float(np.percentile(finite, 90)),
                 'max': float(finite.max()), 'missing': int(values.size - finite.size)}
                if finite.size else {'missing': int(values.size)})
    scatter_data = None
    if scatter is not None:
        scatter_data = {label: (np.array([float(r[scatter]) for r in rows
                                          if r[group] == label]),
                                data[(label, metrics[0])]) for label in groups}
    figure = robustness_figure(os.path.join(out_dir, FIGURE), groups, metrics, data,
                               scatter, scatter_data, title=spec.name)
    return {'kind': 'robustness', 'group': group, 'metrics': metrics,
            'statistics': statistics, 'figure': os.path.basename(figure)}
