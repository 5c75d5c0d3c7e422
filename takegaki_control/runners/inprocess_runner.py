"""Run a scenario in one process: the Servo steps the emulated PyBullet arm directly.

No ROS: each servo cycle reads the potentiometers, calls ``Servo.step`` and
holds the torque for one servo period of plant time (physics substeps in
between, :class:`sim_bridge.EmulatedArm`). The run is deterministic: the same
scenario gives bit-identical series except the measured compute times.

Cycle k (k = 0 … N, N = duration / period) reads the state at t_k = k·P
and steps the servo; the command then acts over [t_k, t_k + P) (or, with
``computation_delay_cycles`` d > 0, over [t_{k+d}, t_{k+d} + P); until the
first command arrives, the arm gets the first command, as if the servo had
been holding it). The last cycle only records the final state. t_k is the
time the servo node reads from the stamp of k·P in whole nanoseconds
(:func:`~takegaki_control.ros.wire.stamp_seconds`; it can differ from k·P in
the last bit, which the devices' friction and backlash amplify over seconds),
so a lock-step run over ROS gives the same samples bit for bit.

The Lyapunov column is H = 1/2 x_dot^T R(x) x_dot + (spring part of the
servo record: 1/2 e^T W e, or e^T K2 e / 2 adaptive), with R the arm's
inertia (the model's, equal to PyBullet's; ``RobotModel.kinetic_energy``, one
compiled call) and x_dot the true joint velocity. With the 'target' gravity bias of (3-36) it adds
V(x) - V(x_bar) - g(x_bar)^T (x - x_bar), which makes H the Lyapunov function
of (3-36) (§3.4); for (3-19) regulation with a step reference dH/dt =
-x_dot^T Q1 x_dot - y_dot^T Q2 y_dot <= 0 (§2.2).
"""

from dataclasses import dataclass
import os
import time

import numpy as np
from sim_bridge import Crank, DEVICE_SECTIONS, EmulatedArm, Plant, substep_plan
from sim_bridge.crank_probe import handle_force_n
from sim_bridge.stepping import DelayQueue

from takegaki_control.analysis.cup_tilt import with_cup_columns
from takegaki_control.analysis.run_outputs import write_run_outputs
from takegaki_control.analysis.time_series import COLUMNS, TimeSeries, TimeSeriesBuilder
from takegaki_control.errors import ConfigError
from takegaki_control.law.servo import Servo
from takegaki_control.law.servo_config import joint_space_map
from takegaki_control.ros.wire import stamp_seconds
from takegaki_control.runners.joint_order import joint_permutation
from takegaki_control.runners.scenario import Scenario
from takegaki_control.task import (Cylindrical, HandOrientation, HandPosition, JointCoordinate,
                                   LinearJointMap, MeasuredCrankAngle)
from takegaki_control.validation import whole_nanoseconds


@dataclass
class RunResult:
    """What :func:`run_inprocess` produced.

    Attributes:
        scenario: The scenario run.
        series: ``TimeSeries`` of the run (one sample per servo cycle).
        loop_wall_time_s: Wall time of the cycle loop, s.
        wall_time_s: Wall time of the whole run (set-up and post-processing too), s.
    """

    scenario: Scenario
    series: object
    loop_wall_time_s: float
    wall_time_s: float

    @property
    def real_time_factor(self):
        """float: Simulated time per wall time of the cycle loop."""
        return self.scenario.duration_s / self.loop_wall_time_s

    @property
    def cycle_wall_time_s(self):
        """float: Mean wall time of one cycle (servo + devices + physics + record), s."""
        return self.loop_wall_time_s / len(self.series)


def component_units(task):
    """Unit of each task component: 'm', 'rad' or '' (dimensionless)."""
    units = []
    model = task.model
    for coordinate in task.coordinates:
        for name in coordinate.names:
            if isinstance(coordinate, HandPosition):
                units.append('m')
            elif isinstance(coordinate, Cylindrical):
                units.append('rad' if name == 'phi' else 'm')
            elif isinstance(coordinate, JointCoordinate):
                index = model.joint_names.index(name)
                units.append('rad' if model.is_revolute[index] else 'm')
            elif isinstance(coordinate, LinearJointMap):
                row = coordinate.matrix[coordinate.names.index(name)]
                units.append('rad' if np.all(model.is_revolute[row != 0.0]) else '')
            elif isinstance(coordinate, MeasuredCrankAngle):
                units.append('rad')
            elif isinstance(coordinate, HandOrientation):
                units.append('')
            else:
                units.append('')
    return dict(zip(task.names, units))


def _metadata(scenario, servo):
    task = servo.task
    metadata = {
        'scenario': scenario.name,
        'description': scenario.description,
        'source': 'inprocess',
        'period_s': scenario.period_s,
        'physics_step_s': scenario.physics_step_s,
        'computation_delay_cycles': scenario.computation_delay_cycles,
        'reference_kind': scenario.servo.reference.kind,
        'gravity_bias': scenario.servo.gravity_bias,
        'adaptive': scenario.servo.adaptive is not None,
        'component_units': component_units(task),
        'urdf': scenario.urdf_path,
        'periodic_components': [n for n, p in zip(task.names, task.periodic) if p],
    }
    names = task.names
    centre = None
    if any(isinstance(c, Cylindrical) for c in task.coordinates):
        centre = list(scenario.servo.cylinder_centre)
    if centre is not None and 'r' in names and 'phi' in names:
        metadata['xy_reference'] = {'centre_world': centre, 'radius': 'r', 'angle': 'phi'}
    return metadata


def run_inprocess(scenario, direct=None):
    """Run a scenario with the Servo stepping the emulated arm directly.

    Args:
        scenario: A :class:`~takegaki_control.runners.scenario.Scenario`.
        direct: Step the plant directly, bypassing ``EmulatedArm`` (same
            physics, bit-identical series, less overhead per cycle). Only
            possible for an ideal arm: no devices, events or crank. None
            (default) chooses it whenever possible.

    Returns:
        RunResult: The time series (columns of ``analysis.time_series``) and timings.
    """
    wall_start = time.perf_counter()
    model = scenario.model
    ideal = (not any(scenario.devices.enabled(name) for name in DEVICE_SECTIONS)
             and len(scenario.events) == 0 and scenario.crank is None)
    if direct and not ideal:
        raise ConfigError('direct', direct, 'needs an ideal arm: no devices, events or crank')
    plant = Plant(scenario.plant_urdf_path, time_step_s=scenario.physics_step_s,
                  gravity_mps2=scenario.gravity_mps2)
    try:
        permutation = joint_permutation(plant.joint_names, model)
        q0 = scenario.initial_positions
        plant.reset_state(q0 if permutation is None else q0[np.argsort(permutation)])
        if ideal if direct is None else direct:
            io = _DirectIo(plant, permutation, scenario.period_s, scenario.physics_step_s)
        else:
            crank = None if scenario.crank is None else Crank(plant, **scenario.crank)
            arm = EmulatedArm(plant, scenario.devices, scenario.events, crank,
                              max_substep_s=scenario.physics_step_s)
            io = _EmulatedIo(arm, permutation, scenario.period_s)
        servo = Servo(model, scenario.servo)
        series = _loop(scenario, servo, io)
    finally:
        plant.close()
    loop_wall_time_s = series.metadata.pop('_loop_wall_time_s')
    return RunResult(scenario, series, loop_wall_time_s, time.perf_counter() - wall_start)


class _DirectIo:
    """The ideal arm: true joint state in, torque held over the period's substeps."""

    crank = None
    direct = True

    def __init__(self, plant, permutation, period_s, physics_step_s):
        self._plant = plant
        self._permutation = permutation
        self._inverse = None if permutation is None else np.argsort(permutation)
        self._substeps, step_s = substep_plan(period_s, physics_step_s)
        plant.set_time_step(step_s)

    def read(self):
        """Return (measured q, crank reading, true q, true q_dot) in model order."""
        plant, permutation = self._plant, self._permutation
        q, q_dot = plant.positions, plant.velocities
        if permutation is not None:
            q, q_dot = q[permutation], q_dot[permutation]
        return q, None, q, q_dot

    def apply(self, command):
        """Hold ``command`` for one period; return per-joint device saturation (None)."""
        if self._inverse is not None:
            command = command[self._inverse]
        forces = command.tolist()
        step = self._plant.step_unchecked
        for _ in range(self._substeps):
            step(forces)
        return None


class _EmulatedIo(_DirectIo):
    """Potentiometers in, amplifiers, transmission, events and crank out (``EmulatedArm``)."""

    direct = False

    def __init__(self, arm, permutation, period_s):
        self._arm = arm
        self._plant = arm.plant
        self._permutation = permutation
        self._inverse = None if permutation is None else np.argsort(permutation)
        self._period_s = period_s
        self._amplifier = arm.amplifier is not None
        self.crank = arm.crank
        self.client_id = arm.plant.client_id

    def read(self):
        """Return (measured q, crank reading, true q, true q_dot) in model order."""
        reading = self._arm.read_sensors()
        plant, permutation = self._plant, self._permutation
        q, q_true, q_dot = reading.joint_positions, plant.positions, plant.velocities
        if permutation is not None:
            q, q_true, q_dot = q[permutation], q_true[permutation], q_dot[permutation]
        return q, reading.crank_angle, q_true, q_dot

    def apply(self, command):
        """Hold ``command`` for one period; return the amplifier's saturation flags or None."""
        if self._inverse is not None:
            command = command[self._inverse]
        applied = self._arm.apply(command, self._period_s)
        if not self._amplifier:
            return None
        saturated = applied.saturated
        return saturated if self._permutation is None else saturated[self._permutation]


#: Columns of every in-process row (``missed`` stays False: in-process runs have no
#: deadline, the plant waits for the servo).
_ROW_COLUMNS = ('t_s', 'q', 'q_dot', 'torque', 'torque_unclamped', 'saturated', 'y', 'y_dot',
                'y_ref', 'y_ref_dot', 'y_ref_ddot', 'error', 'integral', 'potential_energy',
                'kinetic_energy', 'lyapunov', 'cycle_latency_s', 'missed')


def _loop(scenario, servo, io):
    model = scenario.model
    period_ns = whole_nanoseconds('period_s', scenario.period_s)
    cycles = scenario.cycles
    delay = DelayQueue(scenario.computation_delay_cycles)
    crank_names = servo.task.needs_measurements
    target_bias = scenario.servo.gravity_bias == 'target'
    joint_map = joint_space_map(servo.task) if target_bias else None
    bias = None
    crank = io.crank
    m, n = servo.task.dimension, model.dof
    shapes = {'scalar': (), 'joint': (n,), 'task': (m,)}
    columns = {name: np.zeros((cycles + 1,) + shapes[COLUMNS[name][0]], COLUMNS[name][1])
               for name in _ROW_COLUMNS}  # filled row by row: no per-cycle allocation
    (t_column, q_column, q_dot_column, torque_column, unclamped_column, saturated_column,
     y_column, y_dot_column, y_ref_column, y_ref_dot_column, y_ref_ddot_column, error_column,
     integral_column, potential_column, kinetic_column, lyapunov_column,
     latency_column) = (columns[name] for name in _ROW_COLUMNS[:-1])  # missed: all False
    extras = TimeSeriesBuilder(servo.names, model.joint_names)
    clock = time.perf_counter
    kinetic_energy = model.kinetic_energy
    loop_start = clock()
    for k in range(cycles + 1):
        t_s = stamp_seconds(k * period_ns)  # the servo node's clock (module docstring)
        q, crank_angle, q_true, q_dot = io.read()
        if crank is not None:  # true crank rate and grip force at t_k (issue 10 metrics)
            crank_state = (crank.velocity, handle_force_n(crank, io.client_id))
        measured = None
        if crank_names:
            measured = dict.fromkeys(crank_names, crank_angle)
        started = clock()
        torque, record = servo.step(t_s, q, q_dot, measured)
        latency = clock() - started
        if target_bias and bias is None:
            q_bar = np.linalg.solve(joint_map, servo.reference.target)
            bias = (q_bar, model.potential(q_bar), model.gravity(q_bar))
        kinetic = kinetic_energy(q_true, q_dot)  # 1/2 x_dot^T R(x) x_dot, compiled
        lyapunov = kinetic + record.potential_energy
        if bias is not None:
            lyapunov += model.potential(q_true) - bias[1] - float(bias[2] @ (q_true - bias[0]))
        saturated = record.saturated
        if k < cycles:
            device_saturated = io.apply(delay.push(torque))
            if device_saturated is not None:
                saturated = saturated | device_saturated
        t_column[k] = t_s
        q_column[k] = q_true
        q_dot_column[k] = q_dot
        torque_column[k] = torque
        unclamped_column[k] = record.torque_unclamped
        saturated_column[k] = saturated
        y_column[k] = record.y
        y_dot_column[k] = record.y_dot
        y_ref_column[k] = record.y_ref
        y_ref_dot_column[k] = record.y_ref_dot
        y_ref_ddot_column[k] = record.y_ref_ddot
        error_column[k] = record.error
        integral_column[k] = record.integral
        potential_column[k] = record.potential_energy
        kinetic_column[k] = kinetic
        lyapunov_column[k] = lyapunov
        latency_column[k] = latency
        if record.adaptive is not None or crank is not None:
            extra = {'t_s': t_s}
            if record.adaptive is not None:
                extra.update(record.adaptive)
            if crank is not None:
                extra['crank_angle'] = crank_angle
                extra['crank_rate_rad_s'], extra['handle_force_n'] = crank_state
            extras.append(extra)
    loop_wall_time_s = clock() - loop_start
    if len(extras):
        extra_series = extras.build()
        columns.update((name, extra_series[name]) for name in extra_series.columns
                       if name != 't_s')
    series = TimeSeries(columns, servo.names, model.joint_names, _metadata(scenario, servo))
    series.metadata['direct'] = io.direct
    if scenario.draws_hand_trace:
        series = _with_hand_positions(series, model)
    if scenario.analysis.get('cup') is not None:  # the carried cup's tilt (thesis 7-3 ... 7-5)
        series = with_cup_columns(series, model, scenario.analysis['cup'], scenario.gravity_mps2)
    series.metadata['_loop_wall_time_s'] = loop_wall_time_s
    return series


def _with_hand_positions(series, model):
    hand = np.array([model.kinematics(q).hand_position for q in series['q']])
    columns = {name: series[name] for name in series.columns}
    columns['hand_position'] = hand
    return TimeSeries(columns, series.component_names, series.joint_names, series.metadata)


def run_with_comparison(scenario):
    """Run a scenario and, with a ``compare`` section, its comparison run.

    Returns:
        tuple: (RunResult, RunResult of the comparison run or None).
    """
    result = run_inprocess(scenario)
    compared = scenario.compared()
    return result, None if compared is None else run_inprocess(compared)


def run_scenario_inprocess(path, out_dir):
    """Run a scenario file in-process and write ``metrics.json``, figures and the series.

    With a ``compare`` section the comparison run is made too; its metrics go
    under ``compare`` and its response is drawn with the main one.

    Args:
        path: Scenario YAML.
        out_dir: Output directory (created if missing).

    Returns:
        dict: The metrics written to ``out_dir/metrics.json``.
    """
    scenario = Scenario.from_file(path)
    os.makedirs(out_dir, exist_ok=True)
    result, compare = run_with_comparison(scenario)
    timing = {'wall_time_s': result.wall_time_s, 'loop_wall_time_s': result.loop_wall_time_s,
              'real_time_factor': result.real_time_factor}
    return write_run_outputs(result.series, out_dir, scenario,
                             compare_series=None if compare is None else compare.series,
                             extra={'inprocess': timing})
