"""Benchmark: one servo cycle's model work against Pinocchio and PyBullet, same run.

The work timed is what a Cartesian servo cycle needs: gravity torque, hand
pose, the Cartesian-and-orientation task coordinates (x, y, z and the hand
frame axes) and their Jacobian. Prints microseconds per cycle and the ratio
of ours to each peer (lower is better; the goal is <= 3x Pinocchio on the
6-DOF arm).

Run: ``.venv/bin/python bench/bench_model.py [--repeat 5] [--number 2000]``
"""

import argparse
import os
import sys
import timeit

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from takegaki_control import RobotModel, TaskSpace  # noqa: E402

ARMS = {
    'si_4dof': (os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf'), ['x', 'y', 'z', 'e2x',
                                                                       'e2y', 'e3x']),
    'arm_6dof': (os.path.join(ROOT, 'config', 'urdf', 'arm_6dof.urdf'), 'cartesian'),
}


def ours(urdf, spec):
    """Our kernel: one forward pass, gravity, task value and Jacobian."""
    model = RobotModel.from_urdf(urdf)
    space = TaskSpace.from_spec(model, spec)

    def cycle(q):
        kinematics = model.kinematics(q)
        kinematics.gravity()
        space.evaluate(kinematics)
    return model, cycle


def pinocchio(urdf, model):
    """Pinocchio from Python: gravity, frame placement and frame Jacobian."""
    import pinocchio as pin
    pin_model = pin.buildModelFromUrdf(urdf)
    pin_model.gravity.linear = model.gravity_world
    data = pin_model.createData()
    frame = pin_model.getFrameId('hand')
    continuous = [joint.nq == 2 for joint in pin_model.joints[1:]]
    frame_type = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def cycle(q):
        if any(continuous):
            q = np.concatenate([[np.cos(a), np.sin(a)] if c else [a]
                                for a, c in zip(q, continuous)])
        pin.computeGeneralizedGravity(pin_model, data, q)
        pin.framesForwardKinematics(pin_model, data, q)
        data.oMf[frame].rotation
        pin.computeFrameJacobian(pin_model, data, q, frame, frame_type)
    return cycle


def pybullet(urdf, model):
    """PyBullet: inverse dynamics at rest, link state and Jacobian."""
    import pybullet as p
    client = p.connect(p.DIRECT)
    p.setGravity(*model.gravity_world, physicsClientId=client)
    body = p.loadURDF(urdf, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                      physicsClientId=client)
    hand = p.getNumJoints(body, physicsClientId=client) - 1
    movable = [i for i in range(hand + 1)
               if p.getJointInfo(body, i, physicsClientId=client)[2] != p.JOINT_FIXED]
    zeros = [0.0] * model.dof

    def cycle(q):
        positions = q.tolist()
        for index, value in zip(movable, positions):
            p.resetJointState(body, index, value, physicsClientId=client)
        p.calculateInverseDynamics(body, positions, zeros, zeros, physicsClientId=client)
        p.getLinkState(body, hand, computeForwardKinematics=True, physicsClientId=client)
        p.calculateJacobian(body, hand, [0, 0, 0], positions, zeros, zeros,
                            physicsClientId=client)
    return cycle


def best_microseconds(cycle, configurations, repeat, number):
    """Best of ``repeat`` runs of ``number`` cycles, in microseconds per cycle."""
    states = [configurations[i % len(configurations)] for i in range(number)]

    def run():
        for q in states:
            cycle(q)
    return min(timeit.repeat(run, repeat=repeat, number=1)) / number * 1e6


def main(args=None):
    """Print the table of microseconds per cycle and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=5)
    parser.add_argument('--number', type=int, default=2000)
    arguments = parser.parse_args(args)
    print(f'{"arm":>9} {"ours us":>9} {"pin us":>8} {"pybullet us":>11} '
          f'{"ours/pin":>9} {"ours/pybullet":>13}')
    for name, (urdf, spec) in ARMS.items():
        model, our_cycle = ours(urdf, spec)
        configurations = np.random.default_rng(0).uniform(-1.5, 1.5, size=(64, model.dof))
        timings = {'ours': best_microseconds(our_cycle, configurations, arguments.repeat,
                                             arguments.number)}
        for peer, make in (('pin', pinocchio), ('pybullet', pybullet)):
            try:
                timings[peer] = best_microseconds(make(urdf, model), configurations,
                                                  arguments.repeat, arguments.number)
            except ImportError:
                timings[peer] = float('nan')
        print(f'{name:>9} {timings["ours"]:9.1f} {timings["pin"]:8.1f} '
              f'{timings["pybullet"]:11.1f} {timings["ours"] / timings["pin"]:9.2f} '
              f'{timings["ours"] / timings["pybullet"]:13.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
