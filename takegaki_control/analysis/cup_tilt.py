"""Liquid-surface tilt of a cup carried by the hand (thesis §7.4(2), Figs. 7-3 … 7-5).

Quasi-static model: the free surface of the liquid stays normal to the
apparent gravity g - a, a the cup's acceleration (world frame). Its tilt in
the cup is the angle between the cup's axis (pointing out of the opening)
and -(g - a) = a - g. A cylindrical cup of inner radius R, height H, filled
to h spills when the surface at the rim rises above the rim:
h + R tan(tilt) > H, i.e. tilt > atan((H - h) / R). Sloshing (the surface
lagging and overshooting g - a) is not modelled: the threshold is for a
slowly varying tilt, so a margin is kept below it.

Not wired into ``metrics.json`` yet: the cup's geometry and its axis in the
hand frame need a scenario section (issue 10, cup scenarios).
"""

import math

import numpy as np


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
