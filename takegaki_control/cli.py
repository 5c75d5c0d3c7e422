"""The ``takegaki`` command: run scenarios, analyse bags, check gains, sweep, inspect models."""

import argparse
import json
import os
import sys

import numpy as np

from takegaki_control.certificates.gain_certificates import add_check_gains_subcommand
from takegaki_control.errors import ConfigError, EXIT_CONFIG_ERROR, TakegakiError
from takegaki_control.model.robot_model import RobotModel
from takegaki_control.resources import resolve_path
from takegaki_control.ros.realtime_process import REALTIME_PRIORITY, realtime_priority
from takegaki_control.sweeps.sweep_command import add_sweep_subcommand


def _model_command(arguments):
    model = RobotModel.from_urdf(resolve_path(arguments.urdf, 'urdf', field='urdf'),
                                 tip_link=arguments.tip_link)
    q = np.zeros(model.dof) if arguments.q is None else np.array(arguments.q, dtype=float)
    kinematics = model.kinematics(q)
    report = {
        'base_link': model.base_link,
        'tip_link': model.tip_link,
        'joint_names': list(model.joint_names),
        'mass_kg': float(model.body_masses.sum()),
        'q': q.tolist(),
        'gravity_torque': kinematics.gravity().tolist(),
        'hand_position_world': kinematics.hand_position.tolist(),
        'effort_limits': model.effort_limits.tolist(),
    }
    if arguments.json:
        print(json.dumps(report, indent=2))
    else:
        for key, value in report.items():
            print(f'{key:>20}: {value}')
    return 0


def _number(value):
    """A metric for the summary: 3 significant digits, or 'null' when it has none."""
    return 'null' if value is None else f'{value:.3g}'


def _print_run_summary(metrics, out_dir):
    print(f"scenario {metrics['scenario']['name']}: outputs in {os.path.abspath(out_dir)}")
    if os.path.isdir(os.path.join(out_dir, 'bag')):
        print(f"  bag: {os.path.abspath(os.path.join(out_dir, 'bag'))}")
    print(f"  metrics: {os.path.abspath(os.path.join(out_dir, 'metrics.json'))}")
    if metrics.get('figures'):
        print(f"  figures: {', '.join(metrics['figures'])}")
    ros = metrics.get('ros') or {}
    if ros.get('real_time_factor') is not None:
        print(f"  {ros['mode']} over ROS: {ros['real_time_factor']:.3g} x real time "
              f"({ros['cycles_recorded']} cycles in {ros['wall_time_s']:.3g} s)")
    if metrics.get('run', {}).get('loop'):
        print(f"  loop: {metrics['run']['loop']}")
    for name, component in metrics['components'].items():
        print(f"  {name:>8}: final error {_number(component['final_error'])}, "
              f"max error {_number(component['max_error'])}, "
              f"rms {_number(component['rms_error'])}")
    for key, result in metrics['pass']['criteria'].items():
        verdict = 'pass' if result['passed'] else 'FAIL'
        bounds = ', '.join(f'{b} {result[b]}' for b in ('min', 'max') if b in result)
        print(f"  [{verdict}] {key} = {result['value']} ({bounds})")
    return 0 if metrics['pass']['passed'] else 1


def _realtime_priority(arguments):
    """``--realtime-priority``, checked; the runner's default when not given."""
    if arguments.realtime_priority is None:
        return REALTIME_PRIORITY
    if not (arguments.realtime and arguments.transport == 'ros'):
        raise ConfigError('--realtime-priority', arguments.realtime_priority,
                          'applies to --realtime runs over ROS only (lock-step runs keep the '
                          'default scheduler)')
    return realtime_priority(arguments.realtime_priority, field='--realtime-priority')


def _run_command(arguments):
    path = resolve_path(arguments.scenario, 'scenarios', field='scenario')
    priority = _realtime_priority(arguments)
    if arguments.transport == 'inprocess':
        from takegaki_control.runners.inprocess_runner import run_scenario_inprocess
        metrics = run_scenario_inprocess(path, arguments.out)
    else:
        from takegaki_control.runners.domains import check_domain_id
        from takegaki_control.runners.ros_runner import run_scenario_ros
        if arguments.domain_id is not None:
            check_domain_id(arguments.domain_id, field='--domain-id')
        try:
            metrics = run_scenario_ros(path, arguments.out, realtime=arguments.realtime,
                                       domain_id=arguments.domain_id,
                                       realtime_priority=priority)
        except KeyboardInterrupt:
            print(f'takegaki run: interrupted; nodes stopped, bag finalised in '
                  f"{os.path.abspath(os.path.join(arguments.out, 'bag'))}", file=sys.stderr)
            return 130
    return _print_run_summary(metrics, arguments.out)


def _analyze_command(arguments):
    from takegaki_control.runners.bag_replay import write_bag_outputs
    bag = resolve_path(arguments.bag, field='bag')
    out = arguments.out if arguments.out is not None else os.path.dirname(bag)
    metrics = write_bag_outputs(bag, out)
    print(f'recomputed from {bag}')
    return _print_run_summary(metrics, out)


def build_parser():
    """The argument parser of ``takegaki`` and its subcommands."""
    parser = argparse.ArgumentParser(
        prog='takegaki', description='Task-space feedback control with gravity compensation '
        '(Takegaki & Arimoto 1981): runs, analysis and gain checks.')
    commands = parser.add_subparsers(dest='command', required=True)
    model = commands.add_parser('model', help='summarise a URDF chain: joints, mass, gravity')
    model.add_argument('urdf', help='URDF path, or the name of a shipped one (si_4dof.urdf)')
    model.add_argument('--tip-link', default=None, help='hand frame (default: the only leaf)')
    model.add_argument('--q', type=float, nargs='+', default=None, help='joint positions, rad')
    model.add_argument('--json', action='store_true', help='print JSON')
    model.set_defaults(handler=_model_command)
    run = commands.add_parser(
        'run', help='run a scenario, leaving metrics.json, figures (and a bag over ROS)')
    run.add_argument('scenario', help='scenario YAML, or the name of a shipped one (fig6_5.yaml)')
    run.add_argument('--out', required=True, help='output directory')
    run.add_argument('--transport', choices=('ros', 'inprocess'), default='ros',
                     help='ros: bridge, servo and recorder as separate processes (default); '
                     'inprocess: the same core objects stepped directly, no ROS')
    run.add_argument('--realtime', action='store_true',
                     help='ros transport: wall-clock physics instead of lock-step')
    run.add_argument('--realtime-priority', type=int, default=None, metavar='N',
                     help='with --realtime: SCHED_FIFO priority of the bridge and the servo, '
                     f'1-99 (default {REALTIME_PRIORITY}; needs CAP_SYS_NICE or ulimit -r >= N, '
                     'else the nodes '
                     'warn and keep the default scheduler); they also keep idle CPUs polling '
                     '(cpu_dma_latency_us 0, where writable) and run on a CPU each '
                     '(cpu_affinity, with 2 CPUs or more); 0: none of it')
    run.add_argument('--domain-id', type=int, default=None,
                     help='ros transport: ROS_DOMAIN_ID, 0-101 (default: the first of 79-101 '
                     'that no other run on this machine holds)')
    run.set_defaults(handler=_run_command)
    analyze = commands.add_parser(
        'analyze', help='recompute metrics.json and figures of a run from its bag alone')
    analyze.add_argument('bag', help='rosbag2 directory of a run (RUN/bag)')
    analyze.add_argument('--out', default=None,
                         help="output directory (default: the bag's parent directory)")
    analyze.set_defaults(handler=_analyze_command)
    add_check_gains_subcommand(commands)
    add_sweep_subcommand(commands)
    return parser


def main(args=None):
    """Entry point of ``takegaki``; returns the process exit code."""
    arguments = build_parser().parse_args(args)
    try:
        return arguments.handler(arguments)
    except TakegakiError as error:
        print(f'takegaki {arguments.command}: {error}', file=sys.stderr)
        return EXIT_CONFIG_ERROR


if __name__ == '__main__':
    sys.exit(main())
