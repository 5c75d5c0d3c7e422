"""The ``takegaki`` command: run scenarios, analyse bags, check gains, inspect models."""

import argparse
import json
import sys

import numpy as np

from takegaki_control.errors import TakegakiError
from takegaki_control.gain_certificates import add_check_gains_subcommand
from takegaki_control.resources import resolve_path
from takegaki_control.robot_model import RobotModel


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
    add_check_gains_subcommand(commands)
    return parser


def main(args=None):
    """Entry point of ``takegaki``; returns the process exit code."""
    arguments = build_parser().parse_args(args)
    try:
        return arguments.handler(arguments)
    except TakegakiError as error:
        print(f'takegaki {arguments.command}: {error}', file=sys.stderr)
        return 2


if __name__ == '__main__':
    sys.exit(main())
