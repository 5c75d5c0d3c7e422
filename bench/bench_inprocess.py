"""Benchmark: the in-process runner against a bare Servo + Plant loop, same run.

The runner (``takegaki run --transport inprocess``) records every cycle and
computes the Lyapunov function; the peer is the least a closed loop can do:
``Servo.step`` then ``Plant.step_once``, nothing recorded. Prints times real
time at the scenario's servo period (goal: runner >= 20x on S.I at 1 kHz)
and the runner's overhead over the peer.

Run: ``.venv/bin/python bench/bench_inprocess.py [--scenario fig6_5.yaml] [--repeat 3]``
"""

import argparse
import os
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from sim_bridge import Plant  # noqa: E402
from takegaki_control.law.servo import Servo  # noqa: E402
from takegaki_control.resources import resolve_path  # noqa: E402
from takegaki_control.runners.inprocess_runner import run_inprocess  # noqa: E402
from takegaki_control.runners.scenario import Scenario  # noqa: E402


def bare_loop_real_time_factor(scenario):
    """Times real time of Servo.step + Plant.step_once for the scenario's duration."""
    servo = Servo(scenario.model, scenario.servo)
    with Plant(scenario.urdf_path, initial_positions=scenario.initial_positions,
               time_step_s=scenario.period_s, gravity_mps2=scenario.gravity_mps2) as plant:
        started = time.perf_counter()
        for k in range(scenario.cycles):
            torque, _ = servo.step(k * scenario.period_s, plant.positions, plant.velocities)
            plant.step_once(torque)
        return scenario.duration_s / (time.perf_counter() - started)


def main(args=None):
    """Print the best of ``--repeat`` runs of each."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='fig6_5.yaml')
    parser.add_argument('--repeat', type=int, default=3)
    arguments = parser.parse_args(args)
    scenario = Scenario.from_file(resolve_path(arguments.scenario, 'scenarios'))
    runner = max(run_inprocess(scenario).real_time_factor for _ in range(arguments.repeat))
    bare = max(bare_loop_real_time_factor(scenario) for _ in range(arguments.repeat))
    print(f'{scenario.name}: period {scenario.period_s * 1e3:g} ms, {scenario.cycles} cycles')
    print(f'  runner    {runner:6.1f}x real time')
    print(f'  bare loop {bare:6.1f}x real time')
    print(f'  runner / bare loop speed: {runner / bare:.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
