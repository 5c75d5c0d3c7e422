"""Liquid-surface tilt of a cup carried by the hand (thesis §7.4(2), Figs. 7-3 … 7-5).

Quasi-static model: the free surface of the liquid stays normal to the
apparent gravity g - a, a the cup's acceleration (world frame). Its tilt in
the cup is the angle between the cup's axis (pointing out of the opening)
and -(g - a) = a - g. A cylindrical cup of inner radius R, height H, filled
to h spills when the surface at the rim rises above the rim:
h + R tan(tilt) > H, i.e. tilt > atan((H - h) / R). Sloshing (the surface
lagging and overshooting g - a) is not modelled: the threshold is for a
slowly varying tilt, so a margin is kept below it.

A scenario's ``analysis.cup`` section (:func:`cup_config`) gives the cup's
geometry and where it sits in the hand frame; the runners then add the
columns of :func:`with_cup_columns` to the run's series (from the TRUE joint
positions and velocities, not the potentiometer readings), and
``experiment_metrics`` turns them into ``cup_tilt_max_deg``,
``cup_spill_margin_deg``, ``cup_axis_tilt_max_deg`` and ``cup_yaw_drift_deg``.
The cup's mass is not part of this: it is a payload event of the scenario,
in the plant only (the controller's g(x) does not know it).
"""

import math

import numpy as np

from takegaki_control.errors import ConfigError
from takegaki_control.validation import float_vector, mapping, positive

#: Keys of a scenario's ``analysis.cup`` section.
CUP_KEYS = ('radius_m', 'height_m', 'fill_m', 'offset_m', 'axis')
#: Step of the central difference giving the cup's velocity from (q, q_dot), s.
_VELOCITY_STEP_S = 1e-6


def spill_threshold_rad(radius_m, height_m, fill_m):
    """Tilt at which a cylindrical cup spills, rad: atan((H - h) / R).

    Args:
        radius_m: Inner radius R, m, > 0.
        height_m: Inner height H, m, > 0.
        fill_m: Liquid level h at rest, m, 0 <= h <= H.

    Raises:
        ValueError: Non-positive R or H, or h outside [0, H].
    """
    if not (radius_m > 0.0 and height_m > 0.0 and 0.0 <= fill_m <= height_m):
        raise ValueError(f'need R > 0, H > 0, 0 <= h <= H; got R = {radius_m}, '
                         f'H = {height_m}, h = {fill_m}')
    return math.atan2(height_m - fill_m, radius_m)


def hand_acceleration(t_s, position_m):
    """Second derivative of sampled positions, (N, 3), m/s^2 (``numpy.gradient`` twice)."""
    velocity = np.gradient(np.asarray(position_m, dtype=float), t_s, axis=0)
    return np.gradient(velocity, t_s, axis=0)


def liquid_tilt_rad(cup_axis_world, acceleration_mps2, gravity_mps2=(0.0, 0.0, -9.8)):
    """Angle between the cup axis and a - g per sample, rad.

    Args:
        cup_axis_world: (N, 3) direction of the cup's opening in the world.
        acceleration_mps2: (N, 3) cup acceleration a, m/s^2.
        gravity_mps2: Gravity vector g, m/s^2.

    Returns:
        np.ndarray: (N,) tilts in [0, pi].
    """
    axis = np.asarray(cup_axis_world, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    up = np.asarray(acceleration_mps2, dtype=float) - np.asarray(gravity_mps2, dtype=float)
    up = up / np.linalg.norm(up, axis=1, keepdims=True)
    return np.arccos(np.clip(np.sum(axis * up, axis=1), -1.0, 1.0))


def cup_config(field, values):
    """Validate an ``analysis.cup`` section.

    Args:
        field: Dotted field name for errors (``analysis.cup``).
        values: Mapping with ``radius_m``, ``height_m``, ``fill_m`` (m), ``offset_m``
            (the cup's centre in the hand frame, m, default 0) and ``axis`` (the
            direction of its opening in the hand frame, any length > 0).

    Returns:
        dict: The section with floats, the axis normalised and
        ``spill_threshold_rad`` added.

    Raises:
        ConfigError, ConfigTypeError: A missing or invalid value, naming it.
    """
    values = mapping(field, values, CUP_KEYS)
    cup = {}
    for key in ('radius_m', 'height_m', 'fill_m'):
        if key not in values:
            raise ConfigError(f'{field}.{key}', None, 'required')
        cup[key] = positive(f'{field}.{key}', values[key]) if key != 'fill_m' else values[key]
    try:
        cup['spill_threshold_rad'] = spill_threshold_rad(
            cup['radius_m'], cup['height_m'], float(cup['fill_m']))
    except (TypeError, ValueError) as error:
        raise ConfigError(f'{field}.fill_m', values['fill_m'], str(error)) from None
    cup['fill_m'] = float(cup['fill_m'])
    cup['offset_m'] = float_vector(f'{field}.offset_m', values.get('offset_m', [0.0] * 3),
                                   3).tolist()
    if 'axis' not in values:
        raise ConfigError(f'{field}.axis', None, 'required: the opening in the hand frame')
    axis = float_vector(f'{field}.axis', values['axis'], 3)
    norm = float(np.linalg.norm(axis))
    if not norm > 0.0:
        raise ConfigError(f'{field}.axis', values['axis'], 'must not be zero')
    cup['axis'] = (axis / norm).tolist()
    return cup


def _cup_points(model, q, offset, axis):
    kinematics = model.kinematics(q)
    rotation = np.array(kinematics.hand_rotation)
    return kinematics.hand_position + rotation @ offset, rotation @ axis, rotation


def _side_axis(axis):
    """A hand-frame unit vector normal to ``axis`` (the hand axis least along it)."""
    side = np.eye(3)[int(np.argmin(np.abs(axis)))]
    side = side - axis * float(side @ axis)
    return side / np.linalg.norm(side)


def with_cup_columns(series, model, cup, gravity_mps2):
    """Add the carried cup's columns to a series (its true pose from ``q``, ``q_dot``).

    Columns (N samples): ``hand_position`` (N, 3, m; if absent), ``cup_position``
    (N, 3, m), ``cup_axis`` (N, 3, the opening direction), ``cup_acceleration``
    (N, 3, m/s^2: ``numpy.gradient`` over t of the cup's velocity, that from
    (q, q_dot) by a central difference along q_dot), ``cup_tilt_rad`` (N,: the
    liquid-surface tilt, :func:`liquid_tilt_rad`), ``cup_axis_tilt_rad`` (N,:
    the cup axis against the vertical, the tilt at rest) and ``cup_yaw_rad``
    (N,: the cup's turn about the world vertical since t = 0, unwrapped: the
    heading of a hand axis normal to the cup axis, projected on the
    horizontal). ``metadata['cup']`` gets the section (geometry, threshold).

    Args:
        series: ``TimeSeries`` with ``t_s``, ``q`` and ``q_dot`` (true values).
        model: ``RobotModel`` of the arm (``kinematics(q)``).
        cup: A :func:`cup_config` section.
        gravity_mps2: Gravity magnitude, m/s^2 (gravity is -z).

    Returns:
        TimeSeries: A new series with the columns added.
    """
    from takegaki_control.analysis.time_series import TimeSeries

    offset = np.asarray(cup['offset_m'], dtype=float)
    axis = np.asarray(cup['axis'], dtype=float)
    side = _side_axis(axis)
    t_s, q, q_dot = series.t_s, series['q'], series['q_dot']
    count = len(t_s)
    hand = np.full((count, 3), np.nan)
    position = np.full((count, 3), np.nan)
    velocity = np.full((count, 3), np.nan)
    axes = np.full((count, 3), np.nan)
    heading = np.full(count, np.nan)
    h = _VELOCITY_STEP_S
    for i in range(count):
        if not (np.all(np.isfinite(q[i])) and np.all(np.isfinite(q_dot[i]))):
            continue
        position[i], axes[i], rotation = _cup_points(model, q[i], offset, axis)
        hand[i] = model.kinematics(q[i]).hand_position
        ahead = _cup_points(model, q[i] + h * q_dot[i], offset, axis)[0]
        behind = _cup_points(model, q[i] - h * q_dot[i], offset, axis)[0]
        velocity[i] = (ahead - behind) / (2.0 * h)
        side_world = rotation @ side
        heading[i] = math.atan2(side_world[1], side_world[0])
    acceleration = (np.gradient(velocity, t_s, axis=0) if count > 1
                    else np.zeros_like(velocity))
    gravity = (0.0, 0.0, -float(gravity_mps2))
    yaw = np.full(count, np.nan)
    finite = np.isfinite(heading)
    if np.any(finite):
        unwrapped = np.unwrap(heading[finite])
        yaw[finite] = unwrapped - unwrapped[0]
    columns = {name: series[name] for name in series.columns}
    columns.setdefault('hand_position', hand)
    columns.update({
        'cup_position': position, 'cup_axis': axes, 'cup_acceleration': acceleration,
        'cup_tilt_rad': liquid_tilt_rad(axes, acceleration, gravity),
        'cup_axis_tilt_rad': liquid_tilt_rad(axes, np.zeros_like(axes), (0.0, 0.0, -1.0)),
        'cup_yaw_rad': yaw,
    })
    metadata = dict(series.metadata, cup=dict(cup))
    return TimeSeries(columns, series.component_names, series.joint_names, metadata)
