"""A scenario as the parameters of the three nodes of a ROS run (bridge, servo, recorder).

:func:`node_parameters` gives the sections of ``OUT/params.yaml``
(:func:`write_params_file`), so a run can be repeated by hand. The bridge gets
the initial positions in the URDF's joint order, read from the URDF with the
model's reader (no physics engine is started for it).
"""

import os

from sim_bridge.devices.device_config import SECTIONS as DEVICE_SECTIONS
from takegaki_control.errors import ConfigError
from takegaki_control.model.robot_model import DEFAULT_GRAVITY_WORLD
from takegaki_control.model.urdf import urdf_joint_names
from takegaki_control.ros import wire
from takegaki_control.ros.realtime_process import (REALTIME_CPU_LATENCY_US, REALTIME_PRIORITY,
                                                   realtime_priority as checked_priority)
from takegaki_control.ros.servo_parameters import parameters_from_config
from takegaki_control.runners.bag_replay import (CUSTOM_DATA_MODE, CUSTOM_DATA_SCENARIO,
                                                 CUSTOM_DATA_SCENARIO_PATH)
from takegaki_control.runners.joint_order import joint_permutation
import yaml

#: Wall time the bridge waits, once servo and recorder are subscribed, before stepping, s.
START_DELAY_S = 0.5
#: Lock-step: wall time the bridge waits for one command before its policy acts, s.
LOCKSTEP_TIMEOUT_S = 5.0


def _flow(value):
    """A YAML flow string for a mapping/list parameter (one line)."""
    return yaml.safe_dump(value, default_flow_style=True, sort_keys=False,
                          width=1 << 16).strip()


def initial_positions_urdf_order(scenario):
    """The scenario's initial joint positions in the bridge's (URDF) joint order, rad.

    Raises:
        ConfigError: The servo's chain does not hold every movable joint of the URDF.
    """
    urdf_names = urdf_joint_names(scenario.urdf_path)
    if joint_permutation(urdf_names, scenario.model) is None:
        return [float(v) for v in scenario.initial_positions]
    by_name = dict(zip(scenario.model.joint_names, scenario.initial_positions))
    return [float(by_name[name]) for name in urdf_names]


def bridge_parameters(scenario, realtime=False):
    """The bridge node's parameters for a scenario (see ``docs/bridge_node.md``).

    Args:
        scenario: A :class:`~takegaki_control.runners.scenario.Scenario`.
        realtime: Wall-clock stepping instead of lock-step.

    Returns:
        dict: Parameter name -> value (empty arrays and defaults left out).
    """
    raw = scenario.raw
    parameters = {
        'urdf_path': scenario.plant_urdf_path,   # the plant's arm (arm.plant_urdf)
        'initial_positions': initial_positions_urdf_order(scenario),
        'period_s': float(scenario.period_s),
        'physics_step_s': float(scenario.physics_step_s),
        'lockstep': not realtime,
        'lockstep_timeout_s': LOCKSTEP_TIMEOUT_S,
        # Exactly the in-process runner's cycles: states at t = kP, k = 0 .. cycles.
        'duration_s': scenario.cycles * float(scenario.period_s),
        'computation_delay_cycles': int(scenario.computation_delay_cycles),
        'publish_velocity': scenario.servo.velocity_source == 'measured',
        # Ground truth for the analysis when the readings are not the true state.
        'publish_true_state': (scenario.servo.velocity_source != 'measured'
                               or any(scenario.devices.enabled(name) for name in DEVICE_SECTIONS)),
        'gravity_mps2': float(scenario.gravity_mps2),
        'wait_for_servo': True,
        'wait_for_subscribers': 2,
        'start_delay_s': START_DELAY_S,
    }
    if raw.get('devices'):
        parameters['devices'] = _flow(raw['devices'])
    if raw.get('events'):
        parameters['events'] = _flow(raw['events'])
    crank = scenario.crank
    if crank is not None:
        crank = dict(crank)
        parameters['crank_enabled'] = True
        for key in ('radius_m', 'grip', 'hand_link'):
            if key in crank:
                parameters[f'crank_{key}'] = crank.pop(key)
        centre = crank.pop('centre_world', None)
        angle = crank.pop('initial_angle_rad', None)
        if centre is not None:
            parameters['crank_centre_world'] = [float(v) for v in centre]
            if angle is not None:
                crank['initial_angle_rad'] = angle
        elif angle is not None:
            parameters['crank_initial_angle_rad'] = float(angle)
        if crank:
            parameters['crank_options'] = _flow({k: float(v) for k, v in crank.items()})
    return parameters


def servo_node_parameters(scenario, realtime=False):
    """The servo node's parameters for a scenario (``parameters_from_config`` + the node's).

    Raises:
        ConfigError: The scenario needs what the servo node cannot be told
            (another base link or gravity than the URDF root and 9.8 m/s²).
    """
    arm = scenario.raw.get('arm', {})
    if arm.get('base_link') not in (None, scenario.model.base_link):
        raise ConfigError('arm.base_link', arm['base_link'],
                          'the servo node takes the URDF root as its base')
    default_gravity = -float(DEFAULT_GRAVITY_WORLD[2])
    if abs(scenario.gravity_mps2 - default_gravity) > 1e-12:
        raise ConfigError('arm.gravity_mps2', scenario.gravity_mps2,
                          f'the servo node models g = {default_gravity} m/s^2')
    parameters = {name: value for name, value in parameters_from_config(scenario.servo).items()
                  if not (isinstance(value, list) and not value)}
    parameters['urdf_path'] = scenario.urdf_path
    if arm.get('tip_link'):
        parameters['tip_link'] = arm['tip_link']
    parameters['lockstep'] = not realtime
    parameters['use_sim_time'] = True
    if not realtime:  # the state stamps are the bridge's /clock: one message per cycle less
        parameters['clock_from_states'] = True
    return parameters


#: The topics published every cycle, which a real-time recorder reads best effort.
REALTIME_BEST_EFFORT_TOPICS = (
    wire.JOINT_STATES, wire.CRANK_JOINT_STATES, wire.CRANK_GRIP_WRENCH,
    wire.TRUE_JOINT_STATES, wire.JOINT_COMMANDS,
    wire.EFFORT_COMMANDS, wire.TASK_STATE, wire.REFERENCE, wire.ADAPTIVE_GAINS_TOPIC, wire.CLOCK)


def recorder_parameters(bag_dir, custom_data=None, realtime=False):
    """The recorder node's parameters: the bag directory, sim time, ``custom_data``.

    In lock-step the readers keep all (``subscription_depth: 0``): with the
    bridge's and the servo's keep-all writers no cycle is lost however far the
    recorder falls behind; in real time they keep the last 1000 per topic and
    read the per-cycle topics best effort (:data:`REALTIME_BEST_EFFORT_TOPICS`),
    so the bridge's and the servo's writers send each sample to the recorder
    once and never resend to it or wait for it (the control loop pays nothing
    for a recorder that falls behind; what it lost shows as gaps in the analysis).

    Topics (:func:`recorded_topics`): what analysis needs. Lock-step leaves out
    the servo's task state, reference and adaptive gains, which bag replay
    rebuilds exactly through the core servo from the states, commands and
    parameter events (the servo then publishes none of them: nobody listens);
    neither mode records ``/clock`` or ``/effort_controller/commands``.
    """
    parameters = {'output_dir': os.path.abspath(bag_dir), 'use_sim_time': False,
                  'log_time': 'stamp',
                  'topics': list(recorded_topics(realtime))}
    if not realtime:
        parameters['subscription_depth'] = 0
    else:
        parameters['best_effort_topics'] = list(REALTIME_BEST_EFFORT_TOPICS)
    if custom_data:
        parameters['custom_data'] = [f'{key}={value}' for key, value in custom_data.items()]
    return parameters


def scenario_text(scenario):
    """The scenario as YAML text: its file if it has one and it is unchanged, else a dump."""
    path = scenario.source_path
    if path and os.path.isfile(path):
        with open(path, encoding='utf-8') as stream:
            text = stream.read()
        if yaml.safe_load(text) == scenario.raw:
            return text
    return yaml.safe_dump(scenario.raw, sort_keys=False, allow_unicode=True)


def realtime_cpu_affinity(allowed_cpus=None):
    """The CPUs a real-time run pins the bridge and the servo to: a CPU of its own each.

    Each node then keeps its caches warm between cycles and the two never
    wait for each other's CPU; the recorder (default scheduler, nice 10)
    runs on any CPU in their idle time. The last two allowed CPUs are taken
    (CPU 0 often serves the most interrupts).

    Args:
        allowed_cpus: The CPUs the run may use (default: this process's, as
            ``os.sched_getaffinity``).

    Returns:
        dict: ``{'bridge': [cpu], 'servo': [cpu]}``, or ``{}`` (no pinning) with
        fewer than two CPUs or where the platform cannot tell.
    """
    if allowed_cpus is None:
        if not hasattr(os, 'sched_getaffinity'):
            return {}
        allowed_cpus = os.sched_getaffinity(0)
    cpus = sorted(allowed_cpus)
    if len(cpus) < 2:
        return {}
    return {'bridge': [cpus[-2]], 'servo': [cpus[-1]]}


def node_parameters(scenario, bag_dir, realtime=False, text=None,
                    realtime_priority=REALTIME_PRIORITY, allowed_cpus=None):
    """The parameters of the three nodes: ``{'bridge': {...}, 'servo': {...}, 'recorder': {...}}``.

    Args:
        scenario: The scenario.
        bag_dir: The recorder's bag directory.
        realtime: Wall-clock stepping instead of lock-step.
        text: The scenario's YAML for the bag's ``custom_data`` (default
            :func:`scenario_text`).
        realtime_priority: Real time: the bridge's and the servo's
            ``realtime_priority`` (SCHED_FIFO, 1-99; 0 = the default scheduler);
            with a priority they also hold ``cpu_dma_latency_us``
            :data:`~takegaki_control.ros.realtime_process.REALTIME_CPU_LATENCY_US`
            and get a ``cpu_affinity`` of their own
            (:func:`realtime_cpu_affinity`). Lock-step runs take none of them.
        allowed_cpus: The CPUs a real-time run may pin to (default: this process's).

    Raises:
        ConfigError: ``realtime_priority`` is not 0-99.
    """
    realtime_priority = checked_priority(realtime_priority)
    custom_data = {
        CUSTOM_DATA_SCENARIO: scenario_text(scenario) if text is None else text,
        CUSTOM_DATA_SCENARIO_PATH: scenario.source_path or '',
        CUSTOM_DATA_MODE: 'realtime' if realtime else 'lockstep',
    }
    parameters = {'bridge': bridge_parameters(scenario, realtime),
                  'servo': servo_node_parameters(scenario, realtime),
                  'recorder': recorder_parameters(bag_dir, custom_data, realtime)}
    if realtime and realtime_priority:
        cpus = realtime_cpu_affinity(allowed_cpus)
        for node in ('bridge', 'servo'):
            parameters[node]['realtime_priority'] = realtime_priority
            parameters[node]['cpu_dma_latency_us'] = REALTIME_CPU_LATENCY_US
            if node in cpus:
                parameters[node]['cpu_affinity'] = cpus[node]
    return parameters


def write_params_file(path, parameters):
    """Write a ROS 2 parameter file: one ``<node>: {ros__parameters: ...}`` section each."""
    document = {node: {'ros__parameters': values} for node, values in parameters.items()}
    with open(path, 'w', encoding='utf-8') as stream:
        stream.write('# Written by takegaki_control.runners.ros_runner; run a node by hand with\n'
                     '#   <node> --ros-args --params-file THIS_FILE\n')
        yaml.safe_dump(document, stream, sort_keys=False, width=1 << 16, allow_unicode=True)
    return path


def recorded_topics(realtime=False):
    """The topics a run records.

    :data:`~takegaki_control.ros.wire.REPLAY_TOPICS`, in real time also
    :data:`~takegaki_control.ros.wire.MONITOR_TOPICS`.
    Real time is not replayed: a state the servo stepped may be missing from
    the bag (keep-last writers), and the servo pairs a state with the latest
    crank reading, not the one of its stamp.
    """
    return wire.REPLAY_TOPICS + (wire.MONITOR_TOPICS if realtime else ())


def servo_topics(scenario, realtime=False):
    """The servo's per-cycle topics the recorder records for ``scenario`` (the bridge waits)."""
    topics = [wire.JOINT_COMMANDS]
    if realtime:
        topics += [wire.TASK_STATE, wire.REFERENCE]
        if scenario.servo.adaptive is not None:
            topics.append(wire.ADAPTIVE_GAINS_TOPIC)
    return topics
