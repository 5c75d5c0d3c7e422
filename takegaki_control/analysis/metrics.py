"""Run metrics of SPEC §3.5 from a time series, and pass criteria over them.

Definitions (e = y - y_ref per task component, Δy = y_ref(end) - y(start),
both taken over the whole run even when the statistics use a window):

- ``rms_error``: root mean square of e over the samples.
- ``max_error``: max |e|.
- ``final_error``: |e| at the last sample.
- ``settling_time_s``: time from the first sample to the sample after the
  last one with |e| outside the band max(2 % of |Δy|, tolerance); 0 if e
  never leaves the band, None (JSON null) if it is outside at the end.
- ``overshoot``: how far y goes past the final reference in the direction of
  motion, as a fraction of |Δy|: max(0, max_t sign(Δy)(y - y_ref(end))) / |Δy|;
  None where |Δy| <= tolerance (a held component has no direction of motion).

Per run: ``duration_s`` (last minus first time), ``effort_saturation_fraction``
(fraction of cycles with any joint clamped), ``lyapunov_max_increase``
(max over t of H(t) - min_{s<=t} H(s), J), ``cycle`` latency
(``p50_s``, ``p99_s``, ``max_s``), ``missed_cycles`` (cycles flagged missed,
or else with a latency over the servo period), plus ``max_abs_torque_nm``,
``finite`` (every torque and task value finite) and ``adaptive_change``
(per adaptive gain: ``absolute`` = max_t ||K(t) - K(0)||_F and ``relative``
= that / ||K(0)||_F, None when K(0) = 0), ``experiment`` (the §7.4
experiment metrics of ``experiment_metrics.py``). A metric that the series cannot
give (no such column) is None.

Gaps (a real-time run over ROS): a series with an ``answered`` column (bag
replay) may hold states the servo did not answer, or cycles some of whose
messages the recorder did not get. Every metric above is then computed over
the *analysed* cycles, those with the answer, the task value and the
reference known, and the loop's losses are counted, never turned into None:
``cycles_total`` (states the bridge published, from the series' ``loop``
metadata, else the samples), ``cycles_answered`` (the bridge's count of the
answers it took where the metadata has it, else the answers recorded),
``cycles_unanswered``,
``cycles_analysed``, ``steps_missed`` (the bridge's real-time ticks that came
too late; 0 when the series says nothing of it), ``cycles_unanswered_fraction``
and ``steps_missed_fraction`` (of ``cycles_total``), and ``loop`` (one sentence
saying plainly what the loop lost and what the metrics cover).

Pass criteria map a metric key to bounds ``{max: v}`` and/or ``{min: v}``.
Keys: ``<component>.<metric>``, ``*.<metric>`` (every component), a run
metric (``lyapunov_max_increase``, ``cycle.p99_s``,
``adaptive_change.K1.relative`` ...), ``compare.<key>`` (the comparison
run's metric) and ``ratio.<key>`` (comparison run's value / this run's).
"""

import math
import numbers

import numpy as np

from takegaki_control.analysis.experiment_metrics import EXPERIMENT_METRICS, experiment_metrics
from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.ros.wire import ADAPTIVE_GAINS

COMPONENT_METRICS = ('rms_error', 'max_error', 'final_error', 'settling_time_s', 'overshoot')
RUN_METRICS = (
    'duration_s', 'effort_saturation_fraction', 'lyapunov_max_increase', 'cycle.p50_s',
    'cycle.p99_s', 'cycle.max_s', 'missed_cycles', 'max_abs_torque_nm', 'finite',
    'cycles_total', 'cycles_answered', 'cycles_unanswered', 'cycles_analysed', 'steps_missed',
    'cycles_unanswered_fraction', 'steps_missed_fraction',
) + tuple(f'adaptive_change.{gain}.{kind}' for gain in ADAPTIVE_GAINS
          for kind in ('absolute', 'relative')) + tuple(
    f'experiment.{name}' for name in EXPERIMENT_METRICS)  # §7.4 (experiment_metrics.py)
SETTLING_BAND_FRACTION = 0.02
DEFAULT_TOLERANCE = 1e-3


def _number(value):
    """Return a JSON-friendly float (None for NaN/inf/None)."""
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def settling_time(t_s, abs_error, band):
    """Time from ``t_s[0]`` to the sample after the last one with |e| > band.

    Returns:
        float or None: 0.0 if never outside, None if outside at the end.
    """
    outside = np.flatnonzero(abs_error > band)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == abs_error.size - 1:
        return None
    return float(t_s[last + 1] - t_s[0])


def lyapunov_max_increase(values):
    """Max over t of H(t) - min_{s<=t} H(s); 0 for a non-increasing H (NaNs ignored)."""
    values = np.asarray(values, dtype=float)
    values = values[np.isfinite(values)]
    if values.size == 0:
        return None
    return float(np.max(values - np.minimum.accumulate(values)))


def settling_band(delta, tolerance):
    """The settling band of a component: max(2 % of |Δy|, tolerance), task units."""
    return max(SETTLING_BAND_FRACTION * abs(delta), tolerance)


def _tolerance(tolerance, name):
    if isinstance(tolerance, dict):
        return float(tolerance.get(name, DEFAULT_TOLERANCE))
    return float(tolerance)


def component_metrics(series, name, tolerance=DEFAULT_TOLERANCE, mask=None):
    """The five SPEC metrics of one task component.

    Args:
        series: ``TimeSeries`` with ``y`` and ``y_ref`` (``error`` used if present).
        name: Component name.
        tolerance: Settling band floor and the smallest |Δy| with a direction, task units.
        mask: Boolean sample mask of the statistics window, or None for all.
    """
    i = series.component_index(name)
    y_ref = series['y_ref'][:, i]
    error = series.task_error()[:, i]
    if error.size == 0:
        return dict.fromkeys(COMPONENT_METRICS)
    y = y_ref + error  # y on the reference's branch: a periodic phi unwrapped like y_ref
    final_reference = y_ref[-1]
    delta = final_reference - y[0]
    t_s = series.t_s
    if mask is not None:
        y, error, t_s = y[mask], error[mask], t_s[mask]
    if error.size == 0:
        return dict.fromkeys(COMPONENT_METRICS)
    abs_error = np.abs(error)
    band = settling_band(delta, tolerance)
    overshoot = None
    if abs(delta) > tolerance:
        past = float(np.max(np.sign(delta) * (y - final_reference)))
        overshoot = max(0.0, past) / abs(delta) if math.isfinite(past) else None
    outside = np.where(np.isfinite(abs_error), abs_error, np.inf)  # a NaN is never settled
    return {
        'rms_error': _number(np.sqrt(np.mean(error ** 2))),
        'max_error': _number(abs_error.max()),
        'final_error': _number(abs_error[-1]),
        'settling_time_s': settling_time(t_s, outside, band),
        'overshoot': _number(overshoot),
    }


def _cycle_metrics(series, mask, period_s):
    latency = series.get('cycle_latency_s')
    result = {'p50_s': None, 'p99_s': None, 'max_s': None}
    missed = None
    if latency is not None:
        latency = latency[mask]
        latency = latency[np.isfinite(latency)]
        if latency.size:
            result = {'p50_s': _number(np.percentile(latency, 50)),
                      'p99_s': _number(np.percentile(latency, 99)),
                      'max_s': _number(latency.max())}
            if period_s:
                missed = int(np.count_nonzero(latency > period_s))
    if 'missed' in series:
        missed = int(np.count_nonzero(series['missed'][mask]))
    return result, missed


def _adaptive_change(series, mask):
    change = {}
    for gain in ADAPTIVE_GAINS:
        values = series.get(gain)
        if values is None or not np.any(mask):
            change[gain] = {'absolute': None, 'relative': None}
            continue
        values = values[mask]
        initial = values[0]
        axes = tuple(range(1, values.ndim))
        absolute = float(np.max(np.sqrt(np.sum((values - initial) ** 2, axis=axes))))
        scale = float(np.sqrt(np.sum(initial ** 2)))
        change[gain] = {'absolute': _number(absolute),
                        'relative': _number(absolute / scale) if scale > 0.0 else None}
    return change


def analysed_cycles(series):
    """Boolean (N,): the samples the metrics use; all of them unless ``answered`` is a column.

    With an ``answered`` column: answered, and with a finite task error (the
    task value and the reference both known).
    """
    analysed = np.ones(len(series), dtype=bool)
    if 'answered' not in series:
        return analysed
    analysed &= series['answered']
    if 'y_ref' in series and ('error' in series or 'y' in series):
        analysed &= np.all(np.isfinite(series.task_error()), axis=1)
    elif 'y' in series:
        analysed &= np.all(np.isfinite(series['y']), axis=1)
    return analysed


def _percent(part, whole):
    return f'{100.0 * part / whole:.2g} %' if whole else '0 %'


def loop_metrics(series, mask, analysed):
    """The loop's counts (see the module docstring) and the sentence saying them.

    Args:
        series: ``TimeSeries``; its ``metadata['loop']`` (bag replay) gives the
            states published, the mode and the bridge's counters.
        mask: Boolean (N,) statistics window.
        analysed: Boolean (N,) from :func:`analysed_cycles`.
    """
    loop = series.metadata.get('loop') or {}
    whole = bool(np.all(mask))
    if 'answered' in series:
        answered = recorded = int(np.count_nonzero(series['answered'][mask]))
    else:
        answered = recorded = int(np.count_nonzero(mask))
    total = int(np.count_nonzero(mask))
    if whole and isinstance(loop.get('states_published'), int):
        total = max(total, loop['states_published'])
    if whole and isinstance(loop.get('answered'), int):  # the bridge's count: also answers
        answered = min(total, max(answered, loop['answered']))  # the recorder lost
    steps_missed = loop.get('steps_missed') if whole else None
    steps_missed = steps_missed if isinstance(steps_missed, int) else 0
    analysed_count = int(np.count_nonzero(analysed & mask))
    unanswered = total - answered
    counts = {
        'cycles_total': total, 'cycles_answered': answered, 'cycles_unanswered': unanswered,
        'cycles_analysed': analysed_count, 'steps_missed': steps_missed,
        'cycles_unanswered_fraction': unanswered / total if total else 0.0,
        'steps_missed_fraction': steps_missed / total if total else 0.0,
    }
    mode = loop.get('mode') or series.metadata.get('mode') or series.metadata.get('source')
    prefix = f'{mode}: ' if mode else ''
    if unanswered:
        answers = (f'the servo answered {answered} of {total} states ({unanswered} '
                   f'unanswered, {_percent(unanswered, total)})')
    else:
        answers = f'the servo answered every one of the {total} states'
    if steps_missed:
        late = loop.get('late_commands') if whole else None
        late = f', {late} commands came late' if isinstance(late, int) and late else ''
        steps = (f'the bridge missed {steps_missed} steps ({_percent(steps_missed, total)} of '
                 f'the cycles){late}')
    else:
        steps = 'the bridge missed no step'
    if recorded < answered:
        answers += f', {answered - recorded} of the answers are not in the recording'
    if analysed_count == total:
        cover = 'the metrics cover every cycle'
    else:
        cover = (f'the metrics are over the {analysed_count} cycles whose answer, task value '
                 'and reference are known')
    counts['loop'] = f'{prefix}{answers}; {steps}; {cover}.'
    return counts


def compute_metrics(series, tolerance=DEFAULT_TOLERANCE, window_s=None, period_s=None):
    """Metrics of a run (see the module docstring).

    Args:
        series: ``TimeSeries``.
        tolerance: Scalar or mapping component -> tolerance (task units).
        window_s: (start, end) in s to restrict the statistics to, or None.
        period_s: Servo period for ``missed_cycles``; default ``metadata['period_s']``.

    Returns:
        dict: ``{'components': {name: {...}}, 'run': {...}}``, JSON-serialisable.
    """
    t_s = series.t_s
    mask = np.ones(t_s.size, dtype=bool)
    if window_s is not None:
        mask = (t_s >= window_s[0]) & (t_s <= window_s[1])
    if period_s is None:
        period_s = series.metadata.get('period_s')
    analysed = analysed_cycles(series)
    counts = loop_metrics(series, mask, analysed)
    if not np.all(analysed):  # gaps: the statistics over the cycles known in full
        series, mask, t_s = series.select(analysed), mask[analysed], t_s[analysed]
    components = {name: component_metrics(series, name, _tolerance(tolerance, name), mask)
                  for name in series.component_names}
    run = {'duration_s': _number(t_s[mask][-1] - t_s[mask][0]) if np.any(mask) else None}
    saturated = series.get('saturated')
    run['effort_saturation_fraction'] = (
        None if saturated is None or not np.any(mask)
        else float(np.mean(np.any(saturated[mask], axis=1))))
    lyapunov = series.get('lyapunov')
    run['lyapunov_max_increase'] = (None if lyapunov is None
                                    else lyapunov_max_increase(lyapunov[mask]))
    run['cycle'], run['missed_cycles'] = _cycle_metrics(series, mask, period_s)
    torque = series.get('torque')
    run['max_abs_torque_nm'] = (None if torque is None or not np.any(mask)
                                else _number(np.max(np.abs(torque[mask]))))
    finite = [np.all(np.isfinite(series[name][mask])) for name in ('torque', 'y')
              if name in series]
    run['finite'] = bool(all(finite))
    run['adaptive_change'] = _adaptive_change(series, mask)
    run['experiment'] = experiment_metrics(series, None if window_s is None else mask)
    run.update(counts)
    return {'components': components, 'run': run}


# --- pass criteria -----------------------------------------------------------------------

def _path(mapping, parts):
    value = mapping
    for part in parts:
        if not isinstance(value, dict) or part not in value:
            return None
        value = value[part]
    return value


def metric_value(metrics, key):
    """Look up a criterion key (see the module docstring) in a metrics dict; None if absent."""
    head, _, rest = key.partition('.')
    if head == 'compare':
        compare = metrics.get('compare')
        return None if compare is None else metric_value(compare, rest)
    if head == 'ratio':
        base, other = metric_value(metrics, rest), metric_value(metrics, f'compare.{rest}')
        if base is None or other is None or base == 0:
            return None
        return other / base
    if head in metrics.get('components', {}):
        return _path(metrics['components'][head], rest.split('.'))
    return _path(metrics.get('run', {}), key.split('.'))


def _expand(key, component_names):
    prefix = ''
    head, _, rest = key.partition('.')
    if head in ('compare', 'ratio'):
        prefix, key = head + '.', rest
        head, _, rest = key.partition('.')
    if head == '*':
        return [f'{prefix}{name}.{rest}' for name in component_names]
    return [prefix + key]


def check_criterion_key(field, key, component_names):
    """Raise ``ConfigError`` unless ``key`` names a metric for these components."""
    if not isinstance(key, str):
        raise ConfigTypeError(field, key, 'a metric name')
    for expanded in _expand(key, component_names):
        bare = expanded
        if bare.split('.', 1)[0] in ('compare', 'ratio'):
            bare = bare.split('.', 1)[1] if '.' in bare else ''
        head, _, rest = bare.partition('.')
        if head in component_names and rest in COMPONENT_METRICS:
            continue
        if bare in RUN_METRICS:
            continue
        raise ConfigError(field, key,
                          f'unknown metric; use <component>.<{"|".join(COMPONENT_METRICS)}> '
                          f'with a component of {list(component_names)} or *, a run metric '
                          f'{list(RUN_METRICS)}, or one compare./ratio. before either')


def check_bounds(field, bounds):
    """Validate ``{max: v, min: v}`` (at least one) and return it with float values."""
    if not isinstance(bounds, dict):
        raise ConfigTypeError(field, bounds, 'a mapping {max: value} and/or {min: value}')
    unknown = sorted(set(bounds) - {'max', 'min'})
    if unknown:
        raise ConfigError(f'{field}.{unknown[0]}', bounds[unknown[0]],
                          "unknown key; valid keys are ['max', 'min']")
    if not bounds:
        raise ConfigError(field, bounds, 'give max and/or min')
    checked = {}
    for name, value in bounds.items():
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            raise ConfigTypeError(f'{field}.{name}', value, 'a real number')
        if not math.isfinite(value):
            raise ConfigError(f'{field}.{name}', value, 'must be finite')
        checked[name] = float(value)
    return checked


def evaluate_criteria(metrics, criteria, component_names):
    """Check metrics against pass criteria.

    Args:
        metrics: Output of :func:`compute_metrics` (with ``compare`` if any).
        criteria: Mapping key -> ``{max, min}`` (already validated).
        component_names: Task components, for ``*`` keys.

    Returns:
        dict: ``{'passed': bool, 'criteria': {key: {value, max?, min?, passed}}}``;
        a missing (None) value fails.
    """
    results = {}
    for key, bounds in criteria.items():
        for expanded in _expand(key, component_names):
            value = metric_value(metrics, expanded)
            passed = value is not None
            if passed and 'max' in bounds:
                passed = value <= bounds['max']
            if passed and 'min' in bounds:
                passed = value >= bounds['min']
            results[expanded] = dict(bounds, value=value, passed=bool(passed))
    return {'passed': all(r['passed'] for r in results.values()), 'criteria': results}
