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
inertia (the model's, equal to PyBullet's; ``RobotModel.kinetic_energies``,
one compiled call over the recorded rows after the loop, each value that of
``kinetic_energy``) and x_dot the true joint velocity. With the 'target'
gravity bias of (3-36) it adds V(x) - V(x_bar) - g(x_bar)^T (x - x_bar),
which makes H the Lyapunov function of (3-36) (§3.4); for (3-19) regulation
with a step reference dH/dt = -x_dot^T Q1 x_dot - y_dot^T Q2 y_dot <= 0 (§2.2).

The loop does little besides the servo and the plant (``bench/bench_inprocess.py``
measures it against a bare ``Servo.step`` + ``Plant.step_once`` loop): the
servo times are computed before it, each cycle keeps its arrays as one bytes
object, and the columns, energies and H are assembled after it.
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
from takegaki_control.analysis.time_series import TimeSeries, TimeSeriesBuilder
from takegaki_control.errors import ConfigError, InputError
from takegaki_control.law.servo import Servo
from takegaki_control.law.servo_config import joint_space_map
from takegaki_control.runners.joint_order import joint_permutation
from takegaki_control.runners.scenario import Scenario
from takegaki_control.task import (Cylindrical, HandOrientation, HandPosition, JointCoordinate,
                                   LinearJointMap, MeasuredCrankAngle)
from takegaki_control.validation import NANOSECONDS_PER_SECOND, whole_nanoseconds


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


def servo_times(period_ns, count):
    """The servo times of cycles 0 … count - 1: ``stamp_seconds(k * period_ns)``, s.

    Vectorised, and bit for bit the servo node's clock (module docstring):
    integer nanoseconds split as a stamp is, then ``sec + nanosec * 1e-9`` in
    float64, the same operations ``stamp_seconds`` does on Python floats.

    Args:
        period_ns: The servo period, integer ns (> 0).
        count: Number of cycles.

    Returns:
        list: ``count`` floats, s.
    """
    seconds, nanoseconds = np.divmod(np.arange(count, dtype=np.int64) * period_ns,
                                     NANOSECONDS_PER_SECOND)
    return (seconds + nanoseconds * 1e-9).tolist()


#: The per-cycle arrays of a series row, in the order the loop packs their bytes: name,
#: row kind ('joint' n, 'task' m) and dtype (``analysis.time_series.COLUMNS``).
_PACKED_COLUMNS = (('q', 'joint', np.float64), ('q_dot', 'joint', np.float64),
                   ('torque', 'joint', np.float64), ('torque_unclamped', 'joint', np.float64),
                   ('y', 'task', np.float64), ('y_dot', 'task', np.float64),
                   ('y_ref', 'task', np.float64), ('y_ref_dot', 'task', np.float64),
                   ('y_ref_ddot', 'task', np.float64), ('error', 'task', np.float64),
                   ('integral', 'task', np.float64), ('saturated', 'joint', np.bool_))


def _loop(scenario, servo, io):
    # Each cycle packs the bytes of its arrays (the plant state and the ServoRecord's, of
    # the dtypes of _PACKED_COLUMNS) into one bytes object, the cheapest copy while they
    # are in cache (a row write per column costs several times more); the columns, the
    # kinetic energy and the Lyapunov function are assembled after the loop (_columns).
    model = scenario.model
    cycles = scenario.cycles
    times = servo_times(whole_nanoseconds('period_s', scenario.period_s), cycles + 1)
    delay_cycles = scenario.computation_delay_cycles
    push = DelayQueue(delay_cycles).push if delay_cycles else None
    crank_names = servo.task.needs_measurements
    target_bias = scenario.servo.gravity_bias == 'target'
    q_bar = None
    crank = io.crank
    extras = TimeSeriesBuilder(servo.names, model.joint_names)
    with_extras = servo.adaptive is not None or crank is not None
    rows, potentials, latencies, device_saturated = [], [], [], {}
    read, step, apply, pack = io.read, servo.step, io.apply, b''.join
    keep_row, keep_potential, keep_latency = rows.append, potentials.append, latencies.append
    clock = time.perf_counter
    loop_start = clock()
    for k, t_s in enumerate(times):  # t_s: the servo node's clock (module docstring)
        q, crank_angle, q_true, q_dot = read()
        if crank is not None:  # true crank rate and grip force at t_k (issue 10 metrics)
            crank_state = (crank.velocity, handle_force_n(crank, io.client_id))
        measured = None
        if crank_names:
            measured = dict.fromkeys(crank_names, crank_angle)
        started = clock()
        torque, record = step(t_s, q, q_dot, measured)
        keep_latency(clock() - started)
        arrays = (q_true, q_dot, torque, record.torque_unclamped, record.y, record.y_dot,
                  record.y_ref, record.y_ref_dot, record.y_ref_ddot, record.error,
                  record.integral, record.saturated)  # as _PACKED_COLUMNS
        try:
            keep_row(pack(arrays))
        except TypeError:  # a strided array has no contiguous bytes: copy it first
            keep_row(pack(map(np.ascontiguousarray, arrays)))
        keep_potential(record.potential_energy)
        if target_bias and q_bar is None:
            q_bar = np.linalg.solve(joint_space_map(servo.task), servo.reference.target)
        if k < cycles:
            saturated = apply(torque if push is None else push(torque))
            if saturated is not None:
                device_saturated[k] = saturated
        if with_extras:
            extra = {'t_s': t_s}
            if record.adaptive is not None:
                extra.update(record.adaptive)
            if crank is not None:
                extra['crank_angle'] = crank_angle
                extra['crank_rate_rad_s'], extra['handle_force_n'] = crank_state
            extras.append(extra)
    loop_wall_time_s = clock() - loop_start
    columns = _columns(model, servo.task.dimension, times, rows, potentials, latencies,
                       device_saturated, q_bar)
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


def _columns(model, m, times, rows, potentials, latencies, device_saturated, q_bar):
    """The series columns from the loop's packed rows and per-cycle lists.

    Raises:
        InputError: A packed row has not the size of _PACKED_COLUMNS (field
            ``series.row``): an array of another shape or dtype than documented.
    """
    n = model.dof
    layout = np.dtype([(name, dtype, (n if kind == 'joint' else m,))
                       for name, kind, dtype in _PACKED_COLUMNS])
    sizes = set(map(len, rows))
    if sizes != {layout.itemsize}:
        raise InputError('series.row', sorted(sizes), f'expected {layout.itemsize} bytes: the '
                         f'arrays of {[name for name, _, _ in _PACKED_COLUMNS]}')
    packed = np.frombuffer(b''.join(rows), layout)
    columns = {name: packed[name].copy() for name, _, _ in _PACKED_COLUMNS}
    for k, flags in device_saturated.items():  # the amplifiers' saturation too
        columns['saturated'][k] |= flags
    count = len(rows)
    columns.update(t_s=np.array(times), cycle_latency_s=np.array(latencies),
                   missed=np.zeros(count, bool))  # no deadline in-process: the plant waits
    q_true = columns['q']
    kinetic = model.kinetic_energies(q_true, columns['q_dot'])  # 1/2 x_dot^T R(x) x_dot
    potential = np.array(potentials)
    lyapunov = kinetic + potential
    if q_bar is not None:  # (3-36): V(x) - V(x_bar) - g(x_bar)^T (x - x_bar)
        potential_bar, gravity_bar = model.potential(q_bar), model.gravity(q_bar)
        for k, q in enumerate(q_true):
            lyapunov[k] += model.potential(q) - potential_bar - float(gravity_bar @ (q - q_bar))
    columns.update(potential_energy=potential, kinetic_energy=kinetic, lyapunov=lyapunov)
    return columns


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
