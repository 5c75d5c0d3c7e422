"""Metrics of the 6-DOF experiments of thesis §7.4 (issue 10), from a time series.

They sit in ``metrics.json`` under ``run.experiment`` and pass criteria name
them ``experiment.<name>`` (``compare.experiment.<name>``,
``ratio.experiment.<name>``). A metric the series cannot give (no such
column, or not that kind of servo system) is None.

Definitions (e = y - y_ref; for a joint servo system, where the task
components are the joints, the *true* joint error q - y_ref is used, q the
plant's joint positions, not the potentiometer readings):

- ``reference_end_s``: time of the first sample from which y_ref stays
  constant to the end of the run (the reference's T for a cubic or linear
  move), s; the last sample's time if it never settles.
- ``error_at_reference_end``: max over components of |e| at that sample
  (task units: rad for joints).
- ``rms_error_norm``: sqrt(mean over samples of |e|^2), |.| the Euclidean
  norm over all components (meaningful where they share a unit).
- ``joint_time_within_2_steps_s``: time from the first sample to the first
  sample after which every joint's |q - y_ref| stays within 2 potentiometer
  steps (2 pi/2048 rad) to the end; 0 if always, None if outside at the end
  or not a joint system.
- ``joint_final_error_steps``: max over joints of |q - y_ref| at the last
  sample, in potentiometer steps (pi/2048 rad).
- ``hand_time_within_0_5mm_s``, ``hand_time_within_2mm_s``: as
  ``joint_time_within_2_steps_s`` for the Euclidean norm of the errors of
  the hand-position components x, y, z that the servo system has, bounds
  0.5 mm and 2 mm; None without such components.
- ``crank_turn_time_s``: time from the first sample until the crank reading
  first differs from its initial value by 2 pi (linear interpolation
  between samples), s; None if the crank never turns a full turn.
- ``crank_rate_mean_rad_s``, ``crank_rate_cv``,
  ``crank_rate_min_over_mean``: the crank's angular rate w(t) over the
  first turn (over the whole run without a full turn), as the thesis
  measured it: central differences (``np.gradient``) of the crank reading
  ``crank_angle`` (the crank's potentiometer, the servo's phi), rad/s; a
  true-rate column ``crank_rate_rad_s`` (simulation ground truth) is not
  used, so a run in process and one over ROS, whose series carry the same
  readings, give the same numbers. Its mean, its coefficient of variation
  std(w)/|mean(w)| (the smoothness metric: 0 for a perfectly even turn) and
  min(w)/mean(w) (1 for an even turn, <= 0 if the crank stops or turns
  back).
- ``handle_force_max_n``, ``handle_force_rms_n``: max and RMS over samples
  of |F|, F the grip constraint force between hand and handle (column
  ``handle_force_n``: simulation ground truth, the force PyBullet's grip
  constraint applied in the physics step before each sample; over ROS the
  bridge's ``/crank/grip_wrench``), N. None if some sample lacks it.
- ``hand_final_error_mm``: Euclidean norm of the hand-position error (x, y,
  z components the servo system has) at the last sample, mm: from the TRUE
  hand position (column ``hand_position``, model kinematics of the true q)
  where the series has it, else from the servo's error (potentiometer
  readings); None without all three components.
- cup metrics, from the columns ``analysis.cup_tilt.with_cup_columns`` adds
  for a scenario with an ``analysis.cup`` section (thesis 7-3 ... 7-5), None
  without them: ``cup_tilt_max_deg`` (largest liquid-surface tilt in the
  cup, the angle between the cup axis and a - g, deg),
  ``cup_spill_margin_deg`` (the spill threshold atan((H - h) / R) of
  ``metadata['cup']`` minus that, deg: > 0 means no spill),
  ``cup_axis_tilt_max_deg`` (largest tilt of the cup axis from the vertical,
  deg), ``cup_yaw_drift_deg`` (largest |turn of the cup about the vertical|
  since the first sample, deg: the free yaw (e3^6)x) and
  ``cup_yaw_final_deg`` (that turn at the last sample, signed, deg).
- ``torque_saturation_fraction``: fraction of (cycle, joint) pairs whose
  command was limited (servo effort limit or amplifier current limit);
  ``torque_saturation_fraction_max_joint``: the largest per-joint fraction
  (``effort_saturation_fraction`` of the run metrics counts cycles with any
  joint limited).
"""

import math

import numpy as np

from takegaki_control.validation import TWO_PI

#: Resolution of the thesis's angle readings (§7.4(1)), rad.
POTENTIOMETER_STEP_RAD = math.pi / 2048.0
JOINT_BAND_STEPS = 2.0
HAND_BANDS_M = {'hand_time_within_0_5mm_s': 0.5e-3, 'hand_time_within_2mm_s': 2e-3}
HAND_COMPONENTS = ('x', 'y', 'z')
CUP_METRICS = ('cup_tilt_max_deg', 'cup_spill_margin_deg', 'cup_axis_tilt_max_deg',
               'cup_yaw_drift_deg', 'cup_yaw_final_deg')
EXPERIMENT_METRICS = (
    'reference_end_s', 'error_at_reference_end', 'rms_error_norm',
    'joint_time_within_2_steps_s', 'joint_final_error_steps',
) + tuple(HAND_BANDS_M) + (
    'crank_turn_time_s', 'crank_rate_mean_rad_s', 'crank_rate_cv', 'crank_rate_min_over_mean',
    'handle_force_max_n', 'handle_force_rms_n',
    'torque_saturation_fraction', 'torque_saturation_fraction_max_joint',
) + ('hand_final_error_mm',) + CUP_METRICS


def _number(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def time_within(t_s, magnitude, bound):
    """Time from ``t_s[0]`` to the first sample after which ``magnitude`` stays <= ``bound``.

    Returns:
        float or None: 0.0 if always within, None if outside at the last
        sample (a NaN counts as outside).
    """
    outside = ~(np.asarray(magnitude, dtype=float) <= bound)
    indices = np.flatnonzero(outside)
    if indices.size == 0:
        return 0.0
    last = indices[-1]
    if last == outside.size - 1:
        return None
    return float(t_s[last + 1] - t_s[0])


def reference_end_index(y_ref):
    """Index of the first sample from which every component of ``y_ref`` stays constant."""
    y_ref = np.asarray(y_ref, dtype=float)
    if len(y_ref) < 2:
        return 0
    changed = np.flatnonzero(np.any(y_ref[1:] != y_ref[:-1], axis=1))
    return 0 if changed.size == 0 else int(changed[-1] + 1)


def crank_turn_time(t_s, angle_rad):
    """Time until |angle - angle[0]| first reaches 2 pi (interpolated), s; None if never."""
    turned = np.abs(np.asarray(angle_rad, dtype=float) - angle_rad[0])
    reached = np.flatnonzero(turned >= TWO_PI)
    if reached.size == 0:
        return None
    k = int(reached[0])
    if k == 0:
        return 0.0
    fraction = (TWO_PI - turned[k - 1]) / (turned[k] - turned[k - 1])
    return float(t_s[k - 1] + fraction * (t_s[k] - t_s[k - 1]) - t_s[0])


def _joint_error(series):
    """True joint error q - y_ref for a joint servo system, else None."""
    if ('q' not in series or 'y_ref' not in series or not series.joint_names
            or tuple(series.component_names) != tuple(series.joint_names)):
        return None
    return series['q'] - series['y_ref']


def _crank_metrics(series, t_s):
    result = dict.fromkeys(('crank_turn_time_s', 'crank_rate_mean_rad_s', 'crank_rate_cv',
                            'crank_rate_min_over_mean'))
    angle = series.get('crank_angle')
    if angle is None or angle.size < 2 or not np.all(np.isfinite(angle)):
        return result
    turn = crank_turn_time(t_s, angle)
    result['crank_turn_time_s'] = turn
    rate = np.gradient(angle, t_s)  # the reading differenced, as the thesis did
    if turn is not None:
        rate = rate[t_s - t_s[0] <= turn]
    mean = float(np.mean(rate))
    result['crank_rate_mean_rad_s'] = _number(mean)
    if mean != 0.0:
        result['crank_rate_cv'] = _number(np.std(rate) / abs(mean))
        result['crank_rate_min_over_mean'] = _number(np.min(rate * np.sign(mean)) / abs(mean))
    return result


def _hand_final_error_mm(series, error):
    names = series.component_names
    if error is None or not all(name in names for name in HAND_COMPONENTS):
        return None
    hand = [series.component_index(name) for name in HAND_COMPONENTS]
    position = series.get('hand_position')
    if position is not None and 'y_ref' in series:
        final = np.asarray(position[-1], dtype=float) - series['y_ref'][-1, hand]
    else:
        final = error[-1, hand]
    return _number(1e3 * np.linalg.norm(final))


def _cup_metrics(series):
    result = dict.fromkeys(CUP_METRICS)
    tilt, cup = series.get('cup_tilt_rad'), series.metadata.get('cup')
    if tilt is None or cup is None or not np.any(np.isfinite(tilt)):
        return result
    tilt_max = float(np.nanmax(tilt))
    result['cup_tilt_max_deg'] = _number(math.degrees(tilt_max))
    result['cup_spill_margin_deg'] = _number(
        math.degrees(cup['spill_threshold_rad'] - tilt_max))
    axis_tilt = series.get('cup_axis_tilt_rad')
    if axis_tilt is not None and np.any(np.isfinite(axis_tilt)):
        result['cup_axis_tilt_max_deg'] = _number(math.degrees(np.nanmax(axis_tilt)))
    yaw = series.get('cup_yaw_rad')
    if yaw is not None and np.any(np.isfinite(yaw)):
        yaw = np.asarray(yaw, dtype=float)
        yaw = yaw - yaw[np.flatnonzero(np.isfinite(yaw))[0]]
        result['cup_yaw_drift_deg'] = _number(math.degrees(np.nanmax(np.abs(yaw))))
        result['cup_yaw_final_deg'] = _number(math.degrees(yaw[-1]))
    return result


def experiment_metrics(series, mask=None):
    """The experiment metrics of a run (see the module docstring).

    Args:
        series: ``TimeSeries`` of the run.
        mask: Boolean sample mask of the statistics window, or None for all.

    Returns:
        dict: name -> float or None, JSON-serialisable, keys ``EXPERIMENT_METRICS``.
    """
    metrics = dict.fromkeys(EXPERIMENT_METRICS)
    if mask is not None:
        if not np.any(mask):
            return metrics
        times = series.t_s[mask]
        series = series.window(times[0], times[-1])
    t_s = series.t_s
    if t_s.size == 0:
        return metrics
    error = None
    if 'y_ref' in series and ('error' in series or 'y' in series):
        error = series.task_error()
    joint_error = _joint_error(series)
    statistic_error = joint_error if joint_error is not None else error
    if statistic_error is not None and 'y_ref' in series:
        end = reference_end_index(series['y_ref'])
        metrics['reference_end_s'] = _number(t_s[end])
        metrics['error_at_reference_end'] = _number(np.max(np.abs(statistic_error[end])))
        metrics['rms_error_norm'] = _number(
            np.sqrt(np.mean(np.sum(statistic_error ** 2, axis=1))))
    if joint_error is not None:
        worst = np.max(np.abs(joint_error), axis=1)
        metrics['joint_time_within_2_steps_s'] = time_within(
            t_s, worst, JOINT_BAND_STEPS * POTENTIOMETER_STEP_RAD)
        metrics['joint_final_error_steps'] = _number(worst[-1] / POTENTIOMETER_STEP_RAD)
    hand = [series.component_index(name) for name in HAND_COMPONENTS
            if name in series.component_names]
    if hand and error is not None:
        distance = np.sqrt(np.sum(error[:, hand] ** 2, axis=1))
        for key, bound in HAND_BANDS_M.items():
            metrics[key] = time_within(t_s, distance, bound)
    metrics['hand_final_error_mm'] = _hand_final_error_mm(series, error)
    metrics.update(_cup_metrics(series))
    metrics.update(_crank_metrics(series, t_s))
    force = series.get('handle_force_n')
    if force is not None and force.size:
        magnitude = np.sqrt(np.sum(np.asarray(force, dtype=float).reshape(len(t_s), -1) ** 2,
                                   axis=1))
        metrics['handle_force_max_n'] = _number(np.max(magnitude))
        metrics['handle_force_rms_n'] = _number(np.sqrt(np.mean(magnitude ** 2)))
    saturated = series.get('saturated')
    if saturated is not None and saturated.size:
        per_joint = np.mean(np.asarray(saturated, dtype=bool), axis=0)
        metrics['torque_saturation_fraction'] = _number(np.mean(per_joint))
        metrics['torque_saturation_fraction_max_joint'] = _number(np.max(per_joint))
    return metrics
