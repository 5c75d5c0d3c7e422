"""Benchmark: one servo cycle's model work against Pinocchio and PyBullet, same run.

The work timed is what a Cartesian servo cycle needs: gravity torque, hand
pose, the Cartesian-and-orientation task coordinates (x, y, z and the hand
frame axes where the arm has 6 joints or more) and their Jacobian. Arms: the
shipped S.I and 6-DOF arm, and two URDFs we did not write (pybullet_data's
UFACTORY xArm6, a UR5-class 6-DOF arm, and the KUKA iiwa, 7-DOF). Ours, the
peers (and with ``--baseline`` the same code of another checkout, in its own
process) are timed interleaved, ``--repeat`` rounds of ``--number`` cycles;
each figure is the best round. Prints microseconds per cycle and the ratio of
ours to each peer (lower is better; the goal is <= 1.0x Pinocchio).

Run: ``.venv/bin/python bench/bench_model.py [--repeat 15] [--number 640]
[--baseline /tmp/main_checkout] [--rounds 5]``. With ``--baseline`` the
checkouts alternate ``--rounds`` times (one process each) and the median of
each figure over the rounds is printed.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import timeit

import numpy as np

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _pybullet_data(*parts):
    import pybullet_data
    return os.path.join(pybullet_data.getDataPath(), *parts)


def arms(root):
    """Name -> (URDF path, tip link, servo system) of the benchmarked arms."""
    return {
        'si_4dof': (os.path.join(root, 'config', 'urdf', 'si_4dof.urdf'), 'hand',
                    ['x', 'y', 'z', 'e2x', 'e2y', 'e3x']),
        'arm_6dof': (os.path.join(root, 'config', 'urdf', 'arm_6dof.urdf'), 'hand', 'cartesian'),
        'xarm6': (_pybullet_data('xarm', 'xarm6_robot.urdf'), 'link6', 'cartesian'),
        'iiwa7': (_pybullet_data('kuka_iiwa', 'model.urdf'), 'lbr_iiwa_link_7', 'cartesian'),
    }


def ours(urdf, tip, spec):
    """Our kernel as a servo cycle calls it: one compiled pass, gravity, y and J."""
    from takegaki_control import RobotModel, TaskSpace
    model = RobotModel.from_urdf(urdf, tip_link=tip)
    space = TaskSpace.from_spec(model, spec)
    if hasattr(space, 'evaluate_at'):
        def cycle(q):
            kinematics, _, _ = space.evaluate_at(q)
            kinematics.gravity()
    else:  # a checkout from before the fused pass (--baseline)
        def cycle(q):
            kinematics = model.kinematics(q)
            kinematics.gravity()
            space.evaluate(kinematics)
    return model, cycle


def pinocchio(urdf, tip, model):
    """Pinocchio from Python: gravity, frame placement and frame Jacobian."""
    import pinocchio as pin
    pin_model = pin.buildModelFromUrdf(urdf)
    pin_model.gravity.linear = model.gravity_world
    data = pin_model.createData()
    frame = pin_model.getFrameId(tip)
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


def pybullet(urdf, tip, model):
    """PyBullet: inverse dynamics at rest, link state and Jacobian."""
    import pybullet as p
    client = p.connect(p.DIRECT)
    p.setGravity(*model.gravity_world, physicsClientId=client)
    body = p.loadURDF(urdf, useFixedBase=True, flags=p.URDF_USE_INERTIA_FROM_FILE,
                      physicsClientId=client)
    links = [p.getJointInfo(body, i, physicsClientId=client)
             for i in range(p.getNumJoints(body, physicsClientId=client))]
    hand = [info[12].decode() for info in links].index(tip)
    movable = [i for i, info in enumerate(links) if info[2] != p.JOINT_FIXED]
    zeros = [0.0] * len(movable)

    def cycle(q):
        positions = q.tolist()
        for index, value in zip(movable, positions):
            p.resetJointState(body, index, value, physicsClientId=client)
        p.calculateInverseDynamics(body, positions, zeros, zeros, physicsClientId=client)
        p.getLinkState(body, hand, computeForwardKinematics=True, physicsClientId=client)
        p.calculateJacobian(body, hand, [0, 0, 0], positions, zeros, zeros,
                            physicsClientId=client)
    return cycle


def interleaved_microseconds(cycles, configurations, repeat, number):
    """Best of ``repeat`` interleaved rounds of ``number`` cycles each, us per cycle."""
    states = [configurations[i % len(configurations)] for i in range(number)]
    best = {name: float('inf') for name in cycles}
    for _ in range(repeat):
        for name, cycle in cycles.items():
            def run(cycle=cycle):
                for q in states:
                    cycle(q)
            best[name] = min(best[name], timeit.timeit(run, number=1) / number * 1e6)
    return best


def measure(root, repeat, number):
    """{arm: {ours, pin, pybullet: us per cycle}} with ``root``'s takegaki_control."""
    sys.path.insert(0, root)
    timings = {}
    for name, (urdf, tip, spec) in arms(root).items():
        model, our_cycle = ours(urdf, tip, spec)
        configurations = list(np.random.default_rng(0).uniform(-1.5, 1.5, size=(64, model.dof)))
        cycles = {'ours': our_cycle}
        for peer, make in (('pin', pinocchio), ('pybullet', pybullet)):
            try:
                cycles[peer] = make(urdf, tip, model)
            except ImportError:
                pass
        our_cycle(configurations[0])  # compile or load the kernels before timing
        timings[name] = interleaved_microseconds(cycles, configurations, repeat, number)
    return timings


def _worker(root, repeat, number):
    command = [sys.executable, os.path.abspath(__file__), '--worker', root,
               '--repeat', str(repeat), '--number', str(number)]
    return json.loads(subprocess.run(command, check=True, capture_output=True,
                                     text=True).stdout.splitlines()[-1])


def _ratio(timings, peer):
    return timings['ours'] / timings.get(peer, float('nan'))


def main(args=None):
    """Print the table of microseconds per cycle and ratios."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=15)
    parser.add_argument('--number', type=int, default=640)
    parser.add_argument('--baseline', help='a checkout to time the same way (e.g. of main)')
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--worker', help=argparse.SUPPRESS)
    arguments = parser.parse_args(args)
    if arguments.worker:
        print(json.dumps(measure(arguments.worker, arguments.repeat, arguments.number)))
        return 0
    print(f'load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs')
    if not arguments.baseline:
        runs = {'ours': [measure(HERE, arguments.repeat, arguments.number)]}
    else:
        runs = {'ours': [], 'baseline': []}
        for _ in range(arguments.rounds):
            runs['ours'].append(_worker(HERE, arguments.repeat, arguments.number))
            runs['baseline'].append(_worker(arguments.baseline, arguments.repeat,
                                            arguments.number))
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    print(f'{"checkout":>9} {"arm":>9} {"ours us":>8} {"pin us":>7} {"pybullet us":>11} '
          f'{"ours/pin":>9} {"ours/pybullet":>13}')
    for checkout, rounds in runs.items():
        for name in rounds[0]:
            def median(pick, name=name):
                return statistics.median(pick(r[name]) for r in rounds)
            print(f'{checkout:>9} {name:>9} {median(lambda t: t["ours"]):8.2f} '
                  f'{median(lambda t: t.get("pin", float("nan"))):7.2f} '
                  f'{median(lambda t: t.get("pybullet", float("nan"))):11.2f} '
                  f'{median(lambda t: _ratio(t, "pin")):9.2f} '
                  f'{median(lambda t: _ratio(t, "pybullet")):13.2f}')
    if arguments.baseline:
        for name in runs['ours'][0]:
            speedup = statistics.median(b[name]['ours'] / o[name]['ours']
                                        for o, b in zip(runs['ours'], runs['baseline']))
            print(f'{name}: baseline / ours time per cycle {speedup:.2f} (median of rounds)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
