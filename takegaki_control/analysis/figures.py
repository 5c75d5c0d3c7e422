"""PNG figures of a run in the thesis's style (Figs. 6-2 … 6-13), readable at a glance.

Every run gets (:func:`write_figures`):

- ``summary.png``: one page with everything below, small.
- ``response.png``: each task component against its reference, one panel
  each (with a comparison run, as in Figs. 6-10 … 6-13, that run thick grey).
- ``errors.png``: |y - y_ref| on a log axis, one panel per unit (m, rad),
  the tolerance band (1 mm for positions by default) and each component's
  settling time (``metrics.settling_time_s``) marked where it enters its band.
- ``torques.png``: the joint torques in N m, and as a fraction of their
  limits (the servo's effort limits, or the amplifier's if lower) with
  the limits at ±1 and the clamped cycles marked.
- ``xy_trace.png``: the hand's trace in the X-Y plane with its reference
  (the circle of Fig. 6-7, the Cartesian or joint reference mapped to the hand).
- ``lyapunov.png``: H(t) and its kinetic and spring parts on a log axis (a
  linear axis hides the monotone tail).

and, where the run has them (the 6-DOF experiments of §7.4):

- ``crank.png`` (a ``crank_angle`` column, Fig. 7-6): the hand's X and Y
  over time (Fig. 7-6(a)), the crank angle against its reference with the
  full turn marked, the crank rate and the grip force on the handle.
  ``xy_trace.png`` then draws the crank circle (centre and radius of the
  scenario's crank) under the hand's trace (Fig. 7-6(b)).
- ``gains.png`` (adaptive ``K1``, ``K2``, ``K3``, ``k`` columns, Figs. 6-10 …
  6-13, 7-7, 7-8): each adapted gain's diagonal over time, the K3 cut-off at
  T/2 marked (Fig. 7-8).
- ``cup_tilt.png`` (a ``cup_tilt_rad`` column, or hand orientation and a cup,
  Figs. 7-3 … 7-5): the liquid surface's tilt in the cup against the spill
  threshold.

Each figure's title names the thesis figure, the scenario and the law; a
caption line gives the gains; every panel has a legend. What the figures say
about the run besides the series (law, gains, limits, settling times) is a
:class:`FigureInfo`, built from the scenario and the metrics by
:meth:`FigureInfo.from_scenario` (or from the series metadata alone).

The ``*_figure`` functions return the matplotlib ``Figure`` (object API, Agg
canvas: no pyplot state, no display needed); the ``plot_*`` functions write it.
"""

from dataclasses import dataclass, field
import math
import os
import re
import textwrap

import numpy as np

from takegaki_control.analysis.metrics import DEFAULT_TOLERANCE, settling_band

FIGURE_FILES = ('summary.png', 'response.png', 'errors.png', 'torques.png', 'xy_trace.png',
                'lyapunov.png', 'crank.png', 'gains.png', 'cup_tilt.png')
ADAPTIVE_GAINS = ('K1', 'K2', 'K3', 'k')
#: Crank radius when a scenario's crank gives none (``sim_bridge.crank.THESIS_RADIUS_M``).
CRANK_RADIUS_M = 0.175
COMPARE_COLOUR = '0.45'
LIMIT_COLOUR = 'firebrick'
CAPTION_CHARS_PER_IN = 17  # 8 pt text
_FIGURE_NUMBER = re.compile(r'^\s*(Figs?\.\s*\d+-\d+(?:\s*(?:,|and|…|\.\.\.)\s*\d+-\d+)*)')
_SCENARIO_NUMBER = re.compile(r'^fig(\d+)_(\d+)')


# --- what the figures say about a run ----------------------------------------------------

@dataclass(frozen=True)
class FigureInfo:
    """What the figures say about a run besides its series.

    Attributes:
        scenario: Scenario name.
        thesis_figure: The thesis figure reproduced (``'Fig. 6-5'``), or ''.
        law: The control law with its thesis equation numbers and servo system.
        compare_law: The comparison run's law, or ''.
        compare_label: The comparison run's name in the legends, or ''.
        caption: The gains (and the comparison's changes), one line or a few.
        effort_limits_nm: (n,) the torque limit of each joint (N m or N), or None.
        limit_source: What the limits are (``'effort limits'``, ``'amplifier'``).
        tolerance: Component -> tolerance band, task units (the 1 mm band).
        settling_time_s: Component -> ``settling_time_s`` of the metrics
            (None: not settled at the end); empty if unknown.
        compare_settling_time_s: The same for the comparison run.
        lyapunov_max_increase: ``lyapunov_max_increase`` of the metrics, J, or None.
        crank_centre_world: (3,) centre of the crank the hand turns, m, or None.
        crank_radius_m: Its radius, m, or None (no crank).
        k3_cutoff_s: Time from which the acceleration compensation K3 is cut
            off (Fig. 7-8: T/2 of the reference), s, or None.
        cup_spill_threshold_rad: Liquid tilt at which the carried cup spills,
            rad, or None (no cup).
    """

    scenario: str = ''
    thesis_figure: str = ''
    law: str = ''
    compare_law: str = ''
    compare_label: str = ''
    caption: str = ''
    effort_limits_nm: tuple = None
    limit_source: str = 'effort limits'
    tolerance: dict = field(default_factory=dict)
    settling_time_s: dict = field(default_factory=dict)
    compare_settling_time_s: dict = field(default_factory=dict)
    lyapunov_max_increase: float = None
    crank_centre_world: tuple = None
    crank_radius_m: float = None
    k3_cutoff_s: float = None
    cup_spill_threshold_rad: float = None

    @classmethod
    def from_series(cls, series, metrics=None, tolerance=DEFAULT_TOLERANCE):
        """What the series metadata and the metrics tell (no law, gains or limits).

        Args:
            series: ``TimeSeries`` (metadata ``scenario``, ``description``,
                optional ``effort_limits_nm``, ``crank`` = ``{centre_world,
                radius_m}``, ``k3_cutoff_s``, ``cup`` = ``{spill_threshold_rad}``
                or ``{radius_m, height_m, fill_m}``).
            metrics: Output of ``compute_metrics`` (with ``compare``), or None.
            tolerance: Scalar or mapping component -> band, task units.
        """
        metadata = series.metadata
        name = metadata.get('scenario') or ''
        limits = metadata.get('effort_limits_nm')
        crank = metadata.get('crank') or {}
        centre = crank.get('centre_world')
        return cls(scenario=name,
                   thesis_figure=thesis_figure(name, metadata.get('description', '')),
                   effort_limits_nm=None if limits is None else tuple(limits),
                   crank_centre_world=None if centre is None else tuple(centre),
                   crank_radius_m=crank.get('radius_m'),
                   k3_cutoff_s=metadata.get('k3_cutoff_s'),
                   **_cup(metadata.get('cup')),
                   **_from_metrics(series.component_names, metrics, tolerance))

    @classmethod
    def from_scenario(cls, scenario, metrics=None, compared=None):
        """What the scenario, its comparison and the metrics tell.

        Args:
            scenario: The run's ``Scenario``.
            metrics: Output of ``compute_metrics`` (with ``compare``), or None.
            compared: ``scenario.compared()`` if it has a comparison run, or None.
        """
        servo = scenario.servo
        limits = np.asarray(scenario.model.effort_limits if servo.effort_limits is None
                            else servo.effort_limits, dtype=float)
        source = 'effort limits'
        amplifier = getattr(scenario.devices, 'amplifier', None)
        if amplifier and amplifier.get('current_limit_a') is not None:
            device = np.broadcast_to(
                np.asarray(amplifier['torque_constant_nm_per_a'], dtype=float)
                * np.asarray(amplifier['current_limit_a'], dtype=float), limits.shape)
            if np.any(device <= limits):  # the amplifier limits (Chapter 7's 1981 hardware)
                limits, source = np.minimum(limits, device), 'effort / amplifier limits'
        caption = f'{gains_caption(servo)}; servo period {scenario.period_s * 1e3:g} ms'
        compare_law = label = ''
        if compared is not None:
            compare_law = law_name(compared)
            label = scenario.compare_label
            note = scenario.compare.get('description') or compare_law
            caption += f'.  Compare "{label}": {note.strip()}'
        cutoff = None
        if servo.adaptive is not None and servo.adaptive.k3_cutoff:
            duration_s = servo.reference.build(np.zeros(len(scenario.component_names)),
                                               0.0).duration_s
            if math.isfinite(duration_s):
                cutoff = 0.5 * duration_s  # the servo starts its reference at t = 0
        return cls(scenario=scenario.name,
                   thesis_figure=thesis_figure(scenario.name, scenario.description),
                   law=law_name(scenario), compare_law=compare_law, compare_label=label,
                   caption=caption,
                   effort_limits_nm=tuple(float(v) for v in limits), limit_source=source,
                   **_crank(scenario), k3_cutoff_s=cutoff,
                   **_cup(scenario.analysis.get('cup')),
                   **_from_metrics(scenario.component_names, metrics,
                                   scenario.analysis['tolerance']))

    def band(self, name):
        """float: The tolerance band of component ``name``."""
        return float(self.tolerance.get(name, DEFAULT_TOLERANCE))


def _crank(scenario):
    """Crank centre and radius of a scenario, as ``sim_bridge.Crank`` places the crank.

    Without ``centre_world`` the handle is at the hand at the initial
    positions, the centre ``radius`` back along ``initial_angle_rad``.
    """
    crank = scenario.crank
    if crank is None:
        return {'crank_centre_world': None, 'crank_radius_m': None}
    radius_m = float(crank.get('radius_m', CRANK_RADIUS_M))
    centre = crank.get('centre_world')
    if centre is None:
        hand = scenario.model.kinematics(np.asarray(scenario.initial_positions,
                                                    dtype=float)).hand_position
        angle = float(crank.get('initial_angle_rad') or 0.0)
        centre = np.asarray(hand, dtype=float) - radius_m * np.array(
            [math.cos(angle), math.sin(angle), 0.0])
    return {'crank_centre_world': tuple(float(v) for v in centre), 'crank_radius_m': radius_m}


def _cup(cup):
    """Spill threshold of a cup mapping (``spill_threshold_rad`` or its geometry)."""
    if not cup:
        return {'cup_spill_threshold_rad': None}
    from takegaki_control.analysis.cup_tilt import spill_threshold_rad

    threshold = cup.get('spill_threshold_rad')
    if threshold is None and all(key in cup for key in ('radius_m', 'height_m', 'fill_m')):
        threshold = spill_threshold_rad(cup['radius_m'], cup['height_m'], cup['fill_m'])
    return {'cup_spill_threshold_rad': None if threshold is None else float(threshold)}


def _from_metrics(names, metrics, tolerance):
    def settling(section):
        if not section:
            return {}
        return {name: values.get('settling_time_s')
                for name, values in section.get('components', {}).items()}

    metrics = metrics or {}
    if isinstance(tolerance, dict):
        bands = {name: float(tolerance.get(name, DEFAULT_TOLERANCE)) for name in names}
    else:
        bands = dict.fromkeys(names, float(tolerance))
    return {'tolerance': bands, 'settling_time_s': settling(metrics),
            'compare_settling_time_s': settling(metrics.get('compare')),
            'lyapunov_max_increase': metrics.get('run', {}).get('lyapunov_max_increase')}


def thesis_figure(name, description=''):
    """The thesis figure a scenario reproduces: ``'Figs. 6-7, 6-8'`` from its description.

    Falls back to the scenario name (``fig6_5`` -> ``'Fig. 6-5'``); '' if neither tells.
    """
    match = _FIGURE_NUMBER.match(description or '')
    if match:
        return re.sub(r'\s+', ' ', match.group(1))
    match = _SCENARIO_NUMBER.match(name or '')
    return f'Fig. {match.group(1)}-{match.group(2)}' if match else ''


def _servo_system(scenario):
    from takegaki_control.task import (Cylindrical, HandOrientation, HandPosition,
                                       MeasuredCrankAngle, TaskSpace)
    servo = scenario.servo
    task = TaskSpace.from_spec(scenario.model, servo.system, servo.cylinder_centre)
    kinds = {type(coordinate) for coordinate in task.coordinates}
    if Cylindrical in kinds:
        system = 'cylindrical'
    elif HandPosition in kinds:
        system = 'Cartesian'
    elif HandOrientation in kinds or MeasuredCrankAngle in kinds:
        system = 'task'
    else:
        system = 'joint'
    if HandOrientation in kinds:
        system += ' + orientation'
    if MeasuredCrankAngle in kinds:
        system += ' + crank'
    return f'{system} ({", ".join(task.names)})'


def law_name(scenario):
    """The scenario's control law in the thesis's equation numbers, with its servo system.

    E.g. ``'(3-19) task-space regulation, Cartesian (x, y, z, theta4)'``.
    """
    servo = scenario.servo
    adaptive = servo.adaptive
    tracking = servo.reference.kind != 'step'
    if adaptive is not None:
        rates = np.asarray(adaptive.gamma_alpha) + np.asarray(adaptive.gamma_beta)
        adapted = [name for name, rate in zip(('K1', 'K2', 'K3', 'k'), rates) if rate > 0.0]
        if adapted:
            law = f'(5-4) adaptive, (5-11) adapting {", ".join(adapted)}'
        else:
            law = '(5-4) with fixed gains (no adaptation)'
        if adaptive.k3_cutoff:
            law += ', K3 cut off after T/2'
    elif servo.gravity_bias == 'target':
        law = r'(3-36) PD with gravity bias $g(\bar{x})$'
    elif tracking and servo.velocity_feedforward:
        law = '(4-3) tracking'
    else:
        law = '(3-19) task-space regulation'
        if tracking:
            law += f' of a moving ({servo.reference.kind}) reference'
    if servo.gravity_bias == 'reference':
        law += r', gravity bias $g(\bar{x}(t))$'
    if np.any(servo.gains.S) and servo.integral.start != 'never':
        law += ' + (4-15) integral'
    return f'{law}, {_servo_system(scenario)}'


def _number(value):
    return f'{value:.4g}'


def _matrix_text(name, matrix):
    matrix = np.atleast_1d(np.asarray(matrix, dtype=float))
    if not np.any(matrix):
        return f'{name} = 0'
    if matrix.ndim == 1:
        return f'{name} = ({", ".join(_number(v) for v in matrix)})'
    diagonal = np.diag(matrix)
    values = ', '.join(_number(v) for v in diagonal)
    if np.any(matrix - np.diag(diagonal)):
        return f'{name} = full {matrix.shape[0]}×{matrix.shape[1]}, diag({values})'
    if np.all(diagonal == diagonal[0]) and diagonal.size > 1:
        return f'{name} = {_number(diagonal[0])} I'
    return f'{name} = diag({values})'


def gains_caption(servo):
    """The servo's gains as one caption line (``'W = diag(30, 30, 30, 5), Q1 = 0, …'``)."""
    gains = servo.gains
    parts = []
    adaptive = servo.adaptive
    if adaptive is None:
        parts += [_matrix_text('W', gains.W), _matrix_text('Q2', gains.Q2)]
    else:
        parts += [_matrix_text('K1(0)', adaptive.K1), _matrix_text('K2(0)', adaptive.K2),
                  _matrix_text('K3(0)', adaptive.K3), _matrix_text('k(0)', adaptive.k),
                  _matrix_text('γα', adaptive.gamma_alpha),
                  _matrix_text('γβ', adaptive.gamma_beta),
                  _matrix_text('Λ1', np.diag(adaptive.lambda1)),
                  _matrix_text('Λ2', np.diag(adaptive.lambda2))]
    parts.append(_matrix_text('Q1', gains.Q1))
    if np.any(gains.S) and servo.integral.start != 'never':
        start = servo.integral.start
        when = {'after_reference': 'from t = T', 'always': 'from t = 0'}.get(
            start, f'from t = {start} s' if not isinstance(start, str) else start)
        parts.append(f'{_matrix_text("S", gains.S)} {when}')
    return 'Gains: ' + ', '.join(parts)


# --- drawing helpers ------------------------------------------------------------------

def _figure(width_in, height_in):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(width_in, height_in), dpi=100)
    FigureCanvasAgg(figure)
    return figure


def _unit(series, name):
    return series.metadata.get('component_units', {}).get(name, '')


def _label(series, name):
    unit = _unit(series, name)
    return f'{name} [{unit}]' if unit else name


def _unit_groups(series):
    """Component indices grouped by unit, in order of first appearance: [(unit, [i, ...])]."""
    groups = {}
    for i, name in enumerate(series.component_names):
        groups.setdefault(_unit(series, name), []).append(i)
    return list(groups.items())


def _legend(axis, **options):
    options.setdefault('fontsize', 'small')
    options.setdefault('loc', 'best')
    options.setdefault('framealpha', 0.75)
    axis.legend(**options)


def _legend_outside(axes):
    """Move each axis's legend to the right of it, off the curves."""
    for axis in axes:
        axis.legend(*axis.get_legend_handles_labels(), loc='upper left', fontsize='small',
                    bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def _finish(figure, info, what, caption_in=None):
    """Title (thesis figure, scenario, law), caption (gains) and layout."""
    head = ' · '.join(part for part in (info.thesis_figure, info.scenario) if part)
    title = f'{head}: {what}' if head else what
    if info.law:
        title += f'\n{info.law}'
    if info.compare_law and info.compare_law != info.law:
        title += f'\ncompare "{info.compare_label}": {info.compare_law}'
    height_in = figure.get_figheight()
    width = int(figure.get_figwidth() * CAPTION_CHARS_PER_IN)
    lines = textwrap.wrap(info.caption, width) if info.caption else []
    if caption_in is None:
        caption_in = 0.05 + 0.16 * len(lines)
    if lines:
        figure.text(0.01, 0.02 / height_in, '\n'.join(lines), fontsize=8, va='bottom',
                    ha='left', color='0.2')
    figure.suptitle(title, fontsize=11)  # tight_layout makes room for it
    figure.tight_layout(rect=(0.0, caption_in / height_in, 1.0, 1.0))
    return figure


def _save(figure, path):
    figure.savefig(path)
    return path


def _same_curve(t_a, a, t_b, b):
    """Whether two sampled curves coincide (values within rounding).

    Over the common samples (the same times) they must agree; where one run
    is longer, its tail must hold the shorter one's last value (a held
    component of a longer comparison run).
    """
    n = min(t_a.size, t_b.size)
    if n == 0 or not np.allclose(t_a[:n], t_b[:n]):
        return False
    if not np.allclose(a[:n], b[:n], rtol=1e-9, atol=1e-12):
        return False
    tail = a[n:] if t_a.size > n else b[n:]
    return bool(np.allclose(tail, a[n - 1], rtol=1e-9, atol=1e-12))


def _positive(values):
    """``values`` with the non-positive and non-finite ones as NaN (for a log axis)."""
    values = np.array(values, dtype=float)
    values[~(np.isfinite(values) & (values > 0.0))] = np.nan
    return values


def _log_floor(axis, values, floor):
    """Bottom of a log axis: the smallest positive value, not below ``floor``, to a decade."""
    finite = [v[np.isfinite(v)] for v in values]
    finite = np.concatenate(finite) if finite else np.zeros(0)
    if finite.size == 0:
        return
    low = max(float(finite.min()), floor)
    high = float(finite.max())
    bottom = 10.0 ** math.floor(math.log10(low))
    top = 10.0 ** math.ceil(math.log10(high)) if high > 0.0 else 1.0
    axis.set_ylim(bottom, max(top, bottom * 10.0))


# --- panels ---------------------------------------------------------------------------

def _draw_response(axis, series, indices, compare=None, labels=('run', 'compare')):
    """Components ``indices`` (of one unit) and their references over time.

    References dashed black; the comparison run thick grey, its own
    reference dotted where it differs from this run's.
    """
    t_s = series.t_s
    # y drawn as y_ref + error, so a periodic component (phi) follows its unwrapped reference.
    response = series['y_ref'] + series.task_error()
    several = len(indices) > 1
    compare_error = None if compare is None else compare.task_error()
    seen = set()

    def once(label):
        if label in seen:
            return None
        seen.add(label)
        return label

    for i in indices:
        name = series.component_names[i]
        axis.plot(t_s, series['y_ref'][:, i], '--', color='k', linewidth=0.9,
                  label=once('reference'))
        if compare_error is not None and name in compare.component_names:
            j = compare.component_index(name)
            compare_reference = compare['y_ref'][:, j]
            if not _same_curve(compare.t_s, compare_reference, t_s, series['y_ref'][:, i]):
                axis.plot(compare.t_s, compare_reference, ':', color=COMPARE_COLOUR,
                          linewidth=1.0, label=once(f'reference ({labels[1]})'))
            axis.plot(compare.t_s, compare_reference + compare_error[:, j],
                      color=COMPARE_COLOUR, linewidth=2.6, alpha=0.7, label=once(labels[1]))
        axis.plot(t_s, response[:, i], color=f'C{i}' if several else 'C0', linewidth=1.2,
                  label=name if several else labels[0])
    unit = _unit(series, series.component_names[indices[0]])
    if several:
        axis.set_ylabel(f'y [{unit}]' if unit else 'y')
    else:
        axis.set_ylabel(_label(series, series.component_names[indices[0]]))
    axis.grid(True, linewidth=0.3)
    _legend(axis)


def _settling_text(settling_s, band, tolerance, unit):
    """What the legend says of a component's settling time (metrics ``settling_time_s``)."""
    if settling_s is None:
        return 'not settled'
    if settling_s == 0.0:
        return 'never left its band'
    text = f'settles {settling_s:.2f} s'
    if not math.isclose(band, tolerance):
        text += f' (band {_band_text(band, unit)} = 2 % Δy)'
    return text


def _band_text(band, unit):
    if unit == 'm':
        return f'{band * 1e3:.3g} mm'
    return f'{band:.3g} {unit}'.strip()


def _draw_errors(axis, series, indices, info, compare=None, labels=('run', 'compare')):
    """|e| of components ``indices`` on a log axis, tolerance band, settling times marked.

    The settling times are the metrics' (``info.settling_time_s``); each is
    drawn as a vertical dotted line and a marker where |e| enters the
    settling band max(2 % of |Δy|, tolerance) of ``metrics``. The
    comparison run's errors are dashed in the same colours, its settling
    times given in the legend.
    """
    t_s = series.t_s
    signed = series.task_error()
    y_ref = series['y_ref']
    start = t_s[0] if t_s.size else 0.0
    unit = _unit(series, series.component_names[indices[0]])
    compare_error = None if compare is None else np.abs(compare.task_error())
    drawn = []
    marked = False
    for i in indices:
        name = series.component_names[i]
        colour = f'C{i}'
        values = _positive(np.abs(signed[:, i]))
        label = name if np.any(np.isfinite(values)) else f'{name}: |e| = 0 throughout'
        if compare_error is not None and name in compare.component_names:
            other = _positive(compare_error[:, compare.component_index(name)])
            axis.plot(compare.t_s, other, '--', color=colour, linewidth=1.0, alpha=0.75)
            drawn.append(other)
        if name in info.settling_time_s and t_s.size and np.any(np.isfinite(values)):
            settling_s = info.settling_time_s[name]
            tolerance = info.band(name)
            delta = y_ref[-1, i] - (y_ref[0, i] + signed[0, i])  # Δy as in metrics
            band = settling_band(delta, tolerance)
            label += ': ' + _settling_text(settling_s, band, tolerance, unit)
            if compare_error is not None and name in info.compare_settling_time_s:
                other_s = info.compare_settling_time_s[name]
                label += f'; {labels[1]} ' + _settling_text(other_s, band, band, unit)
            if settling_s:
                axis.axvline(start + settling_s, color=colour, linestyle=':', linewidth=1.2)
                axis.plot([start + settling_s], [band], 'v', color=colour, markersize=7)
                marked = True
        axis.plot(t_s, values, color=colour, linewidth=1.2, label=label)
        drawn.append(values)
    if compare_error is not None:
        axis.plot([], [], '--', color='0.3', linewidth=1.0, label=f'dashed: {labels[1]}')
    if marked:
        axis.plot([], [], 'v:', color='0.3', label='settling time (metrics)')
    bands = sorted({info.band(series.component_names[i]) for i in indices})
    for band in bands:
        axis.axhline(band, color='k', linestyle='--', linewidth=1.0,
                     label=f'{_band_text(band, unit)} band')
    _log_floor(axis, drawn, floor=min(bands) * 1e-4)
    axis.set_yscale('log')
    axis.set_ylabel(f'|y - ȳ| [{unit}]' if unit else '|y - ȳ|')
    axis.grid(True, which='major', linewidth=0.3)
    axis.grid(True, which='minor', linewidth=0.15, alpha=0.5)
    _legend(axis)


def _limits(series, info):
    if info.effort_limits_nm is None or 'torque' not in series:
        return None
    limits = np.asarray(info.effort_limits_nm, dtype=float)
    if limits.shape != (series['torque'].shape[1],):
        return None
    return limits


def _joint_names(series):
    count = series['torque'].shape[1]
    names = series.joint_names
    return names if len(names) == count else tuple(f'joint {j + 1}' for j in range(count))


def _draw_torques(axis, series, info):
    """Joint torques in N m; each limit a dashed ±line where it is within 1.5x the peak.

    A limit far above every torque would flatten the curves: its legend
    entry says it is off scale instead (the fraction panel shows it).
    """
    t_s, torque = series.t_s, series['torque']
    limits = _limits(series, info)
    peak = float(np.nanmax(np.abs(torque))) if torque.size else 0.0
    shown = False
    for j, name in enumerate(_joint_names(series)):
        colour = f'C{j}'
        label = f'{name} (peak {np.nanmax(np.abs(torque[:, j])):.3g}'
        if limits is not None and math.isfinite(limits[j]):
            label += f' / ±{limits[j]:g}'
            if limits[j] <= 1.5 * peak:
                for sign in (1.0, -1.0):
                    axis.axhline(sign * limits[j], color=colour, linestyle='--',
                                 linewidth=0.9)
                shown = True
            else:
                label += ', off scale'
        axis.plot(t_s, torque[:, j], color=colour, linewidth=1.1, label=label + ')')
    if shown:
        axis.plot([], [], '--', color='0.3', linewidth=0.9, label=f'dashed: {info.limit_source}')
    axis.set_ylabel('τ [N m]')
    axis.grid(True, linewidth=0.3)
    _legend(axis, ncols=2 if torque.shape[1] > 4 else 1)


def _draw_torque_fraction(axis, series, info):
    """Torques over their limits with the limits at ±1 and the clamped cycles marked."""
    t_s, torque = series.t_s, series['torque']
    limits = _limits(series, info)
    if limits is None:
        axis.text(0.5, 0.5, 'no torque limits known', transform=axis.transAxes,
                  ha='center', va='center')
        axis.plot([], [], ' ', label='no limits')
        _legend(axis)
        return
    saturated = series.get('saturated')
    for j, name in enumerate(_joint_names(series)):
        if not (math.isfinite(limits[j]) and limits[j] > 0.0):
            continue
        fraction = torque[:, j] / limits[j]
        peak = float(np.nanmax(np.abs(torque[:, j]))) if torque.size else 0.0
        label = f'{name}: peak {100.0 * peak / limits[j]:.3g} % of ±{limits[j]:g}'
        if saturated is not None and saturated.shape == torque.shape:
            clamped = saturated[:, j]
            if np.any(clamped):
                label += f', clamped {100.0 * np.mean(clamped):.1f} %'
                axis.plot(t_s[clamped], fraction[clamped], '.', color=f'C{j}', markersize=3)
        axis.plot(t_s, fraction, color=f'C{j}', linewidth=1.1, label=label)
    for sign in (1.0, -1.0):
        axis.axhline(sign, color=LIMIT_COLOUR, linestyle='--', linewidth=1.2,
                     label=f'{info.limit_source} ±1' if sign > 0 else None)
    axis.set_ylim(-1.15, 1.15)
    axis.set_ylabel('τ / limit')
    axis.grid(True, linewidth=0.3)
    _legend(axis, ncols=2 if torque.shape[1] > 3 else 1)


def _reference_trace(series):
    """(x, y) of the hand's reference, or None: the circle of metadata, else ``hand_reference``."""
    reference = series.metadata.get('xy_reference')
    if reference is not None:
        centre = np.asarray(reference['centre_world'], dtype=float)
        radius = series['y_ref'][:, series.component_index(reference['radius'])]
        angle = series['y_ref'][:, series.component_index(reference['angle'])]
        return centre[0] + radius * np.cos(angle), centre[1] + radius * np.sin(angle), centre
    if 'hand_reference' in series:
        hand = series['hand_reference']
        return hand[:, 0], hand[:, 1], None
    return None


def _draw_crank_circle(axis, info):
    """The circle the crank's handle runs on and its centre (Fig. 7-6(b)), if a crank."""
    if info is None or info.crank_centre_world is None or not info.crank_radius_m:
        return
    centre, radius_m = info.crank_centre_world, info.crank_radius_m
    angle = np.linspace(0.0, 2.0 * math.pi, 181)
    # on top of the hand's trace: a point grip keeps the hand on it
    axis.plot(centre[0] + radius_m * np.cos(angle), centre[1] + radius_m * np.sin(angle),
              '--', color='C2', linewidth=1.4, zorder=3,
              label=f'crank circle (r = {radius_m * 1e3:.0f} mm)')
    axis.plot([centre[0]], [centre[1]], '+', color='C2', markersize=10, zorder=3,
              label='crank centre')


def _draw_xy(axis, series, compare=None, labels=('run', 'compare'), info=None):
    """The hand's X-Y trace, its reference, start and end; the comparison thick grey.

    With a crank (``info.crank_centre_world``) its circle and centre as well.
    """
    _draw_crank_circle(axis, info)
    trace = _reference_trace(series)
    if trace is not None:
        x_ref, y_ref, centre = trace
        known = np.flatnonzero(np.isfinite(x_ref) & np.isfinite(y_ref))
        if known.size and np.ptp(x_ref[known]) + np.ptp(y_ref[known]) > 0.0:
            axis.plot(x_ref, y_ref, 'k--', linewidth=1.0, label='reference')  # not for a step
        if centre is not None:
            axis.plot([centre[0]], [centre[1]], 'k+', markersize=9, label='circle centre')
        elif known.size:
            axis.plot([x_ref[known[-1]]], [y_ref[known[-1]]], 'k*', markersize=9,
                      label='target')
    if compare is not None and 'hand_position' in compare:
        hand = compare['hand_position']
        axis.plot(hand[:, 0], hand[:, 1], color=COMPARE_COLOUR, linewidth=2.6, alpha=0.7,
                  label=labels[1])
    hand = series['hand_position']
    axis.plot(hand[:, 0], hand[:, 1], color='C0', linewidth=1.2, label=labels[0])
    finite = np.flatnonzero(np.all(np.isfinite(hand[:, :2]), axis=1))
    first, last = hand[finite[0]], hand[finite[-1]]
    axis.plot([first[0]], [first[1]], 'o', color='C0', markersize=5, label='start')
    axis.plot([last[0]], [last[1]], 's', color='C3', markersize=5, label='end')
    axis.set_aspect('equal', adjustable='datalim')
    axis.set_xlabel('X [m]')
    axis.set_ylabel('Y [m]')
    axis.grid(True, linewidth=0.3)
    _legend(axis)


def _draw_lyapunov(axis, series, info, compare=None, labels=('run', 'compare')):
    """H(t), its kinetic and spring parts on a log axis (non-positive values left out)."""
    t_s = series.t_s
    drawn = []
    if compare is not None and 'lyapunov' in compare:
        other = _positive(compare['lyapunov'])
        axis.plot(compare.t_s, other, color=COMPARE_COLOUR, linewidth=2.6, alpha=0.7,
                  label=f'H ({labels[1]})')
        drawn.append(other)
    label = 'H'
    if info.lyapunov_max_increase is not None:
        label += f' (largest rise {info.lyapunov_max_increase:.2g} J)'
    values = _positive(series['lyapunov'])
    axis.plot(t_s, values, color='C0', linewidth=1.6, label=label)
    drawn.append(values)
    for name, colour, text in (('kinetic_energy', 'C1', r'kinetic $\dot{x}^T R \dot{x}/2$'),
                               ('potential_energy', 'C2', r'spring $e^T W e/2$')):
        if name in series:
            values = _positive(series[name])
            axis.plot(t_s, values, color=colour, linewidth=0.8, label=text)
            drawn.append(values)
    peak = max((float(np.nanmax(v)) for v in drawn if np.any(np.isfinite(v))), default=1.0)
    _log_floor(axis, drawn, floor=peak * 1e-10)
    axis.set_yscale('log')
    axis.set_xlabel('t [s]')
    axis.set_ylabel('H [J]')
    axis.grid(True, which='major', linewidth=0.3)
    _legend(axis)


def _has_crank(series):
    return 'crank_angle' in series and np.any(np.isfinite(series['crank_angle']))


def _crank_reference(series):
    """The crank component's reference (the carrot), or None."""
    if 'crank' in series.component_names and 'y_ref' in series:
        return series['y_ref'][:, series.component_index('crank')]
    return None


def _draw_hand_xy_time(axis, series, compare=None, labels=('run', 'compare')):
    """The hand's X and Y over time (Fig. 7-6(a)); the comparison thick grey."""
    for k, name in enumerate('XY'):
        if compare is not None and _has_hand(compare):
            axis.plot(compare.t_s, compare['hand_position'][:, k], color=COMPARE_COLOUR,
                      linewidth=2.6, alpha=0.7, label=f'{name} ({labels[1]})')
        axis.plot(series.t_s, series['hand_position'][:, k], color=f'C{k}', linewidth=1.2,
                  label=f'hand {name}')
    axis.set_ylabel('hand [m]')
    axis.grid(True, linewidth=0.3)
    _legend(axis)


def _draw_crank_angle(axis, series, compare=None, labels=('run', 'compare')):
    """Crank angle turned since the start, its reference, the full turn and when it is made."""
    from takegaki_control.analysis.experiment_metrics import crank_turn_time

    t_s, angle = series.t_s, series['crank_angle']
    start = angle[np.flatnonzero(np.isfinite(angle))[0]]
    reference = _crank_reference(series)
    if reference is not None:
        axis.plot(t_s, reference - start, 'k--', linewidth=0.9, label='reference φ̄ - φ(0)')
    if compare is not None and _has_crank(compare):
        other = compare['crank_angle']
        axis.plot(compare.t_s, other - other[np.flatnonzero(np.isfinite(other))[0]],
                  color=COMPARE_COLOUR, linewidth=2.6, alpha=0.7, label=labels[1])
    axis.plot(t_s, angle - start, color='C0', linewidth=1.2, label=f'φ - φ(0) ({labels[0]})')
    axis.axhline(2.0 * math.pi, color=LIMIT_COLOUR, linestyle=':', linewidth=1.0,
                 label='one turn (2π)')
    turn_s = crank_turn_time(t_s, angle) if np.all(np.isfinite(angle)) else None
    if turn_s is not None:
        axis.axvline(t_s[0] + turn_s, color='C0', linestyle=':', linewidth=1.2,
                     label=f'turned in {turn_s:.2f} s')
    axis.set_ylabel('crank φ [rad]')
    axis.grid(True, linewidth=0.3)
    _legend(axis)


def _crank_rate(series):
    rate = series.get('crank_rate_rad_s')
    if rate is not None:
        return np.asarray(rate, dtype=float), 'true rate'
    angle = series['crank_angle']
    return np.gradient(angle, series.t_s), 'rate (differenced reading)'


def _draw_crank_rate(axis, series, compare=None, labels=('run', 'compare')):
    """The crank's rate with its mean and variation (``crank_rate_*`` of the metrics)."""
    from takegaki_control.analysis.experiment_metrics import experiment_metrics

    if compare is not None and _has_crank(compare):
        axis.plot(compare.t_s, _crank_rate(compare)[0], color=COMPARE_COLOUR, linewidth=2.6,
                  alpha=0.7, label=labels[1])
    rate, what = _crank_rate(series)
    axis.plot(series.t_s, rate, color='C0', linewidth=1.0, label=what)
    metrics = experiment_metrics(series)
    mean = metrics['crank_rate_mean_rad_s']
    if mean is not None:
        text = f'mean {mean:.3g} rad/s'
        if metrics['crank_rate_cv'] is not None:
            text += f', CV {metrics["crank_rate_cv"]:.2f}'
        axis.axhline(mean, color='k', linestyle='--', linewidth=0.9, label=text)
    axis.axhline(0.0, color='0.5', linewidth=0.6)
    axis.set_ylabel('dφ/dt [rad/s]')
    axis.grid(True, linewidth=0.3)
    _legend(axis)


def _force_magnitude(series):
    force = np.asarray(series['handle_force_n'], dtype=float).reshape(len(series), -1)
    return np.sqrt(np.sum(force ** 2, axis=1))


def _draw_handle_force(axis, series, compare=None, labels=('run', 'compare')):
    """|F| of the grip on the crank's handle, with its maximum and RMS."""
    if compare is not None and 'handle_force_n' in compare:
        axis.plot(compare.t_s, _force_magnitude(compare), color=COMPARE_COLOUR, linewidth=2.6,
                  alpha=0.7, label=labels[1])
    magnitude = _force_magnitude(series)
    finite = magnitude[np.isfinite(magnitude)]
    label = '|F| at the handle'
    if finite.size:
        label += f' (max {finite.max():.3g} N, RMS {np.sqrt(np.mean(finite ** 2)):.3g} N)'
    axis.plot(series.t_s, magnitude, color='C3', linewidth=1.0, label=label)
    axis.set_ylabel('|F| [N]')
    axis.grid(True, linewidth=0.3)
    _legend(axis)


def _adaptive_values(series, name):
    """(N, m) values of gain ``name``: the diagonal of a matrix gain, k as it is."""
    values = np.asarray(series[name], dtype=float)
    return np.diagonal(values, axis1=1, axis2=2) if values.ndim == 3 else values


def _varies(values):
    finite = values[np.all(np.isfinite(values), axis=1)]
    return finite.size > 0 and bool(np.any(np.ptp(finite, axis=0) > 0.0))


def _shown_gains(series):
    """The adaptive gains to draw: those that change during the run, else all present."""
    present = [name for name in ADAPTIVE_GAINS if name in series]
    changing = [name for name in present if _varies(_adaptive_values(series, name))]
    return changing or present


def _draw_gain(axis, series, name, info, compare=None, labels=('run', 'compare')):
    """One adaptive gain over time: each diagonal entry (K1, K2, K3) or entry (k).

    A comparison run that adapts the same gain is drawn dashed in the same colours.
    """
    values = _adaptive_values(series, name)
    names = series.component_names
    other = None
    if compare is not None and name in compare:
        other = _adaptive_values(compare, name)
        if other.shape[1] != values.shape[1]:
            other = None
    for i in range(values.shape[1]):
        label = names[i] if i < len(names) else f'{i + 1}'
        if other is not None:
            axis.plot(compare.t_s, other[:, i], '--', color=f'C{i}', linewidth=0.9, alpha=0.75)
        axis.plot(series.t_s, values[:, i], color=f'C{i}', linewidth=1.1, label=label)
    if other is not None:
        axis.plot([], [], '--', color='0.3', linewidth=0.9, label=f'dashed: {labels[1]}')
    if name == 'K3' and info.k3_cutoff_s is not None:
        axis.axvline(info.k3_cutoff_s, color=LIMIT_COLOUR, linestyle='--', linewidth=1.2,
                     label=f'K3 cut off (t > T/2 = {info.k3_cutoff_s:g} s)')
    what = 'k' if name == 'k' else f'diag {name}'
    axis.set_ylabel(f'{what}{"" if _varies(values) else " (constant)"}')
    axis.grid(True, linewidth=0.3)
    _legend(axis, ncols=2 if values.shape[1] > 3 else 1)


def cup_tilt(series):
    """Tilt of the liquid surface in the carried cup per sample, rad, or None.

    The series's ``cup_tilt_rad`` column, which the in-process runner and the
    bag replay add with ``cup_tilt.with_cup_columns`` when the scenario has
    an ``analysis.cup``.
    """
    if 'cup_tilt_rad' in series:
        return np.asarray(series['cup_tilt_rad'], dtype=float)
    return None


def _draw_cup_tilt(axis, series, info, compare=None, labels=('run', 'compare')):
    """The liquid's tilt in the cup, degrees, against the spill threshold."""
    if compare is not None:
        other = cup_tilt(compare)
        if other is not None:
            axis.plot(compare.t_s, np.degrees(other), color=COMPARE_COLOUR, linewidth=2.6,
                      alpha=0.7, label=labels[1])
    tilt = np.degrees(cup_tilt(series))
    peak = float(np.nanmax(tilt)) if np.any(np.isfinite(tilt)) else math.nan
    axis.plot(series.t_s, tilt, color='C0', linewidth=1.2,
              label=f'liquid tilt (peak {peak:.3g}°)')
    threshold = info.cup_spill_threshold_rad
    if threshold is not None:
        limit = math.degrees(threshold)
        axis.axhline(limit, color=LIMIT_COLOUR, linestyle='--', linewidth=1.2,
                     label=f'spill threshold {limit:.3g}° (margin {limit - peak:.3g}°)')
        spilled = tilt > limit
        if np.any(spilled):
            axis.plot(series.t_s[spilled], tilt[spilled], '.', color=LIMIT_COLOUR,
                      markersize=3, label=f'above: {100.0 * np.mean(spilled):.1f} % of cycles')
        axis.set_ylim(0.0, 1.15 * max(limit, peak if math.isfinite(peak) else 0.0))
    axis.set_ylabel('tilt [deg]')
    axis.grid(True, linewidth=0.3)
    _legend(axis)


# --- figures --------------------------------------------------------------------------

def _info(series, info):
    return FigureInfo.from_series(series) if info is None else info


def response_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """Each task component and its reference over time, one panel each.

    Args:
        series: ``TimeSeries`` with ``y`` and ``y_ref``.
        compare: Optional second ``TimeSeries`` (same components) drawn thick,
            with its own reference dotted where that differs from this run's.
        labels: Legend names of ``series`` and ``compare``.
        info: ``FigureInfo``; default from the series metadata.

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    count = len(series.component_names)
    figure = _figure(11.0, 2.0 * count + 1.3)
    axes = figure.subplots(count, 1, sharex=True, squeeze=False)[:, 0]
    for i, axis in enumerate(axes):
        _draw_response(axis, series, [i], compare, labels)
    axes[-1].set_xlabel('t [s]')
    _legend_outside(axes)
    return _finish(figure, info, 'response y(t) and reference ȳ(t)')


def errors_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """|y - y_ref| on a log axis, one panel per unit, tolerance band and settling times.

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    groups = _unit_groups(series)
    figure = _figure(11.0, 3.2 * len(groups) + 1.3)
    axes = figure.subplots(len(groups), 1, sharex=True, squeeze=False)[:, 0]
    for axis, (_, indices) in zip(axes, groups):
        _draw_errors(axis, series, indices, info, compare, labels)
    axes[-1].set_xlabel('t [s]')
    _legend_outside(axes)
    return _finish(figure, info, 'task errors |y - ȳ| (log), band and settling times')


def torques_figure(series, info=None):
    """Joint torques in N m and as fractions of their limits (needs ``torque``).

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    figure = _figure(11.0, 6.6)
    top, bottom = figure.subplots(2, 1, sharex=True)
    _draw_torques(top, series, info)
    _draw_torque_fraction(bottom, series, info)
    bottom.set_xlabel('t [s]')
    _legend_outside((top, bottom))
    return _finish(figure, info, 'joint torques and their limits')


def xy_trace_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """The hand's trace in the X-Y plane (needs the ``hand_position`` column).

    The reference is drawn from ``metadata['xy_reference']`` =
    ``{centre_world, radius, angle}`` (a circle about that centre) or from a
    ``hand_reference`` column (the reference mapped to the hand).

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    figure = _figure(8.5, 6.8)
    axis = figure.subplots()
    _draw_xy(axis, series, compare, labels, info)
    _legend_outside((axis,))
    return _finish(figure, info, 'hand trace in the X-Y plane')


def lyapunov_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """H(t) with its kinetic and spring parts on a log axis (needs ``lyapunov``).

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    figure = _figure(11.0, 4.6)
    axis = figure.subplots()
    _draw_lyapunov(axis, series, info, compare, labels)
    _legend_outside((axis,))
    return _finish(figure, info, 'Lyapunov function H(t) (log)')


def crank_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """A crank turned by the hand (Fig. 7-6; needs ``crank_angle``).

    Panels: the hand's X and Y over time (Fig. 7-6(a), with ``hand_position``),
    the crank angle turned against its reference with the full turn marked,
    the crank rate with its mean and coefficient of variation, and the grip
    force on the handle (with ``handle_force_n``).

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    panels = ([_draw_hand_xy_time] if _has_hand(series) else []) + [
        _draw_crank_angle, _draw_crank_rate] + (
        [_draw_handle_force] if 'handle_force_n' in series else [])
    figure = _figure(11.0, 2.4 * len(panels) + 1.3)
    axes = figure.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for axis, draw in zip(axes, panels):
        draw(axis, series, compare, labels)
    axes[-1].set_xlabel('t [s]')
    _legend_outside(axes)
    what = 'turning the crank: ' + ', '.join(
        (['hand X, Y'] if _has_hand(series) else []) + ['crank angle', 'rate']
        + (['grip force'] if 'handle_force_n' in series else []))
    return _finish(figure, info, what)


def gains_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """The adaptive gains over time (needs ``K1``, ``K2``, ``K3`` or ``k``).

    One panel per gain that changes during the run (all present ones if none
    does): the diagonal of K1, K2, K3, the entries of k; the K3 cut-off at
    T/2 (``info.k3_cutoff_s``, Fig. 7-8) marked; a comparison run's gains
    (where it adapts them too) dashed.

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    names = _shown_gains(series)
    figure = _figure(11.0, 2.6 * len(names) + 1.3)
    axes = figure.subplots(len(names), 1, sharex=True, squeeze=False)[:, 0]
    for axis, name in zip(axes, names):
        _draw_gain(axis, series, name, info, compare, labels)
    axes[-1].set_xlabel('t [s]')
    _legend_outside(axes)
    return _finish(figure, info, 'adaptive gains (5-11) over time')


def cup_tilt_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """The liquid's tilt in the carried cup against the spill threshold (Figs. 7-3 … 7-5).

    Needs ``cup_tilt_rad`` (:func:`cup_tilt`); the threshold is
    ``info.cup_spill_threshold_rad``.

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    figure = _figure(11.0, 4.2)
    axis = figure.subplots()
    _draw_cup_tilt(axis, series, info, compare, labels)
    axis.set_xlabel('t [s]')
    _legend_outside((axis,))
    return _finish(figure, info, 'liquid tilt in the cup and the spill threshold')


def _has_cup(series, info):
    tilt = cup_tilt(series)
    return tilt is not None and bool(np.any(np.isfinite(tilt)))


def _has_gains(series):
    return any(name in series for name in ADAPTIVE_GAINS)


def _has_hand(series):
    """Whether the series has hand positions to draw (gaps where a bag lost states)."""
    return ('hand_position' in series
            and np.any(np.all(np.isfinite(series['hand_position'][:, :2]), axis=1)))


def _has_lyapunov(series):
    return 'lyapunov' in series and np.any(np.isfinite(series['lyapunov']))


def _moving(series, indices):
    """The components of ``indices`` whose reference or response moves by more than 1 cm/rad."""
    y_ref = series['y_ref']
    error = series.task_error()
    step = 10.0 * DEFAULT_TOLERANCE
    return [i for i in indices
            if np.nanmax(y_ref[:, i]) - np.nanmin(y_ref[:, i]) > step
            or abs(y_ref[-1, i] - y_ref[0, i] - error[0, i]) > step]


def summary_figure(series, compare=None, labels=('run', 'compare'), info=None):
    """One page: the moving components, every error per unit, torques, H, X-Y trace.

    Held components get no response panel (a flat line): their error panel
    shows them.

    Returns:
        matplotlib.figure.Figure
    """
    info = _info(series, info)
    groups = [indices for _, indices in _unit_groups(series)]
    moving = [shown for shown in (_moving(series, indices) for indices in groups) if shown]
    if not moving:
        moving = groups
    held = [name for i, name in enumerate(series.component_names)
            if not any(i in shown for shown in moving)]
    bottom = [name for name, present in (('torques', 'torque' in series),
                                         ('lyapunov', _has_lyapunov(series)),
                                         ('xy', _has_hand(series))) if present]
    extra = _summary_extras(series, info)
    columns = math.lcm(len(moving), len(groups), max(len(bottom), 1), max(len(extra), 1))
    figure = _figure(15.0, 12.5 + (3.6 if extra else 0.0))
    grid = figure.add_gridspec(2 + bool(bottom) + bool(extra), columns)
    rows = ((0, moving, 'response and reference'
             + (f' ({", ".join(held)} held: see errors)' if held else '')),
            (1, groups, '|error| (log), band, settling times'))
    first = None
    for row, sets, title in rows:
        span = columns // len(sets)
        for k, indices in enumerate(sets):
            axis = figure.add_subplot(grid[row, k * span:(k + 1) * span], sharex=first)
            first = first or axis
            if row == 0:
                _draw_response(axis, series, indices, compare, labels)
            else:
                _draw_errors(axis, series, indices, info, compare, labels)
                axis.set_xlabel('t [s]')
            axis.set_title(title, fontsize=10)
    span = columns // max(len(bottom), 1)
    for k, name in enumerate(bottom):
        axis = figure.add_subplot(grid[2, k * span:(k + 1) * span])
        if name == 'torques':
            _draw_torques(axis, series, info)
            axis.set_title('joint torques and their limits', fontsize=10)
            axis.set_xlabel('t [s]')
        elif name == 'lyapunov':
            _draw_lyapunov(axis, series, info, compare, labels)
            axis.set_title('H(t) (log)', fontsize=10)
        else:
            _draw_xy(axis, series, compare, labels, info)
            axis.set_title('hand in the X-Y plane', fontsize=10)
    span = columns // max(len(extra), 1)
    for k, (title, draw) in enumerate(extra):
        axis = figure.add_subplot(grid[2 + bool(bottom), k * span:(k + 1) * span])
        draw(axis, compare, labels)
        axis.set_title(title, fontsize=10)
        axis.set_xlabel('t [s]')
    return _finish(figure, info, 'summary')


def _summary_extras(series, info):
    """The summary's experiment row: [(title, draw(axis, compare, labels))]."""
    extra = []
    if _has_crank(series):
        extra.append(('crank angle and one turn', lambda axis, compare, labels:
                      _draw_crank_angle(axis, series, compare, labels)))
        extra.append(('crank rate', lambda axis, compare, labels:
                      _draw_crank_rate(axis, series, compare, labels)))
        if 'handle_force_n' in series:
            extra.append(('grip force on the handle', lambda axis, compare, labels:
                          _draw_handle_force(axis, series, compare, labels)))
    if _has_gains(series):
        for name in _shown_gains(series)[-2:]:  # K3 and k where they adapt
            extra.append((f'adaptive {name}', lambda axis, compare, labels, name=name:
                          _draw_gain(axis, series, name, info, compare, labels)))
    if _has_cup(series, info):
        extra.append(('liquid tilt in the cup', lambda axis, compare, labels:
                      _draw_cup_tilt(axis, series, info, compare, labels)))
    return extra


# --- writing --------------------------------------------------------------------------

def plot_response(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`response_figure` to ``path``; return ``path``."""
    return _save(response_figure(series, compare, labels, info), path)


def plot_errors(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`errors_figure` to ``path``; return ``path``."""
    return _save(errors_figure(series, compare, labels, info), path)


def plot_torques(series, path, info=None):
    """Write :func:`torques_figure` to ``path``; return ``path``."""
    return _save(torques_figure(series, info), path)


def plot_xy_trace(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`xy_trace_figure` to ``path``; return ``path``."""
    return _save(xy_trace_figure(series, compare, labels, info), path)


def plot_lyapunov(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`lyapunov_figure` to ``path``; return ``path``."""
    return _save(lyapunov_figure(series, compare, labels, info), path)


def plot_crank(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`crank_figure` to ``path``; return ``path``."""
    return _save(crank_figure(series, compare, labels, info), path)


def plot_gains(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`gains_figure` to ``path``; return ``path``."""
    return _save(gains_figure(series, compare, labels, info), path)


def plot_cup_tilt(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`cup_tilt_figure` to ``path``; return ``path``."""
    return _save(cup_tilt_figure(series, compare, labels, info), path)


def plot_summary(series, path, compare=None, labels=('run', 'compare'), info=None):
    """Write :func:`summary_figure` to ``path``; return ``path``."""
    return _save(summary_figure(series, compare, labels, info), path)


def figures_of(series, compare=None, labels=('run', 'compare'), info=None):
    """The figures the series supports, as (file name, draw) in the order of ``FIGURE_FILES``.

    ``draw()`` returns the matplotlib ``Figure`` (see :func:`write_figures` for
    which series get which figure).

    Returns:
        list of (str, callable)
    """
    info = _info(series, info)
    compare_hand = compare if compare is not None and _has_hand(compare) else None
    figures = [
        ('summary.png', True, lambda: summary_figure(series, compare, labels, info)),
        ('response.png', True, lambda: response_figure(series, compare, labels, info)),
        ('errors.png', True, lambda: errors_figure(series, compare, labels, info)),
        ('torques.png', 'torque' in series, lambda: torques_figure(series, info)),
        ('xy_trace.png', _has_hand(series),
         lambda: xy_trace_figure(series, compare_hand, labels, info)),
        ('lyapunov.png', _has_lyapunov(series),
         lambda: lyapunov_figure(series, compare, labels, info)),
        ('crank.png', _has_crank(series), lambda: crank_figure(series, compare, labels, info)),
        ('gains.png', _has_gains(series), lambda: gains_figure(series, compare, labels, info)),
        ('cup_tilt.png', _has_cup(series, info),
         lambda: cup_tilt_figure(series, compare, labels, info)),
    ]
    return [(name, draw) for name, wanted, draw in figures if wanted]


def write_figures(series, out_dir, compare=None, labels=('run', 'compare'), info=None):
    """Write every figure the series supports into ``out_dir``.

    Args:
        series: ``TimeSeries`` of the run.
        out_dir: Directory (created if missing).
        compare: ``TimeSeries`` of the comparison run, or None.
        labels: Legend names of the run and the comparison.
        info: ``FigureInfo``; default from the series metadata.

    Returns:
        list of str: Paths written, in the order of ``FIGURE_FILES``:
        ``summary.png``, ``response.png``, ``errors.png``, ``torques.png``
        (with a ``torque`` column), ``xy_trace.png`` (with hand positions,
        finite at one sample at least), ``lyapunov.png`` (with H),
        ``crank.png`` (with a ``crank_angle`` column), ``gains.png`` (with
        adaptive gains), ``cup_tilt.png`` (with the cup's tilt, :func:`cup_tilt`).
    """
    os.makedirs(out_dir, exist_ok=True)
    return [_save(draw(), os.path.join(out_dir, name))
            for name, draw in figures_of(series, compare, labels, info)]
