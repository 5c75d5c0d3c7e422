"""Gain map: settling time and overshoot over two gain scales, with the certificates' verdicts.

For a sweep of two grid axes (e.g. W and Q2 scales of Fig. 6-5's Ca.C.S.),
each map is the largest of its columns per row (``maps: {title: [columns]}``,
e.g. the settling times of x, y, z), drawn as a heat map over the two axes.
Every point's gains are checked by ``check_gains`` (what ``takegaki
check-gains`` prints) on its scenario file, and the verdicts are drawn over
the maps: (4-13) (LQ-optimality conditions, for every law) as a marker per
cell, (3-40) where it applies (joint PD law (3-36)) as hatching of the
cells it does not certify; where it does not apply (gravity_bias 'current',
law (3-19): H never increases for any W, Q >= 0) the figure says so.
Settings: ``x``, ``y`` (grid axis columns), ``maps``.
"""

import os

import numpy as np

from takegaki_control.certificates.gain_certificates import check_gains
from takegaki_control.errors import ConfigError
from takegaki_control.validation import mapping, string

KEYS = ('kind', 'x', 'y', 'maps')
FIGURE = 'gain_map.png'


def _verdict(check):
    """'holds', 'fails' or 'n/a' (skipped) of one check of ``check_gains``."""
    if 'skipped' in check:
        return 'n/a'
    if 'error' in check:
        return 'fails'
    if check.get('equation') == '(3-40)':
        return 'holds' if check['certified_globally'] else 'fails'
    return 'holds' if check.get('thesis_conditions') else 'fails'


def analyse_gain_map(spec, out_dir, rows):
    """Verdicts per point, the maps and their figure; return the summary."""
    from takegaki_control.sweeps.figures import gain_map_figure

    settings = mapping('analysis', spec.analysis, KEYS)
    axes = [string(f'analysis.{key}', settings.get(key), non_empty=True) for key in 'xy']
    for key, column in zip('xy', axes):
        if column not in spec.axis_names:
            raise ConfigError(f'analysis.{key}', column,
                              f'not a grid axis of this sweep; axes: {list(spec.axis_names)}')
    maps = mapping('analysis.maps', settings.get('maps'), required=True)
    for title, columns in maps.items():
        if not isinstance(columns, list) or any(c not in rows[0] for c in columns):
            raise ConfigError(f'analysis.maps.{title}', columns,
                              f'a list of table columns; columns: {list(rows[0])}')
    verdicts = []
    for row in rows:
        checks = check_gains(os.path.join(out_dir, row['scenario']))['checks']
        verdicts.append({'(3-40)': _verdict(checks['(3-40)']),
                         '(4-13)': _verdict(checks['(4-13)']),
                         '(3-40) reason': checks['(3-40)'].get('skipped')})
    values = {}
    for title, columns in maps.items():
        values[title] = np.array([np.nan if any(row[c] is None for c in columns)
                                  else max(row[c] for c in columns) for row in rows])
    x = np.array([row[axes[0]] for row in rows], dtype=float)
    y = np.array([row[axes[1]] for row in rows], dtype=float)
    figure = gain_map_figure(os.path.join(out_dir, FIGURE), x, y, values, verdicts, axes,
                             title=spec.name)
    by_point = [{'point': row['point'], axes[0]: row[axes[0]], axes[1]: row[axes[1]],
                 **{title: (None if np.isnan(v[i]) else float(v[i]))
                    for title, v in values.items()},
                 '(3-40)': verdicts[i]['(3-40)'], '(4-13)': verdicts[i]['(4-13)']}
                for i, row in enumerate(rows)]
    reasons = sorted({v['(3-40) reason'] for v in verdicts if v['(3-40) reason']})
    return {'kind': 'gain_map', 'x': axes[0], 'y': axes[1], 'maps': maps,
            'points': len(rows),
            '(4-13)_holds': sum(v['(4-13)'] == 'holds' for v in verdicts),
            '(3-40)_holds': sum(v['(3-40)'] == 'holds' for v in verdicts),
            '(3-40)_not_applicable': reasons, 'by_point': by_point,
            'figure': os.path.basename(figure)}
