"""Benchmark: the in-process runner against a bare Servo + Plant loop, same run.

The runner (``takegaki run --transport inprocess``) records every cycle and
computes the Lyapunov function; the peer is the least a closed loop can do:
``Servo.step`` then ``Plant.step_once``, nothing recorded. The two alternate,
``--repeat`` times each; each figure is the best. Prints times real time at
the scenario's servo period and the runner's speed over the peer's (goal:
within 5 %, i.e. >= 0.95).

With ``--baseline PATH`` (a checkout of another commit, e.g. ``git archive
main | tar -x -C /tmp/main``) the same measurement runs in one process per
checkout, alternating ``--rounds`` times, and the medians over the rounds and
this checkout's speed over the baseline's are printed (goal for the bare
loop: 1.5x).

The whole-run figures swing by 10-20 % on a shared machine (other processes
slow the servo and PyBullet, whose time is most of a cycle). ``--overhead``
adds a load-robust figure: the CPU time per cycle of the runner's own work,
its whole ``_loop`` with instant stand-ins for ``Servo.step`` and the plant
(a fixed state and record every cycle), and the runner / bare loop speed it
implies, bare / (bare + own) per cycle (if the servo and the plant cost the
same in both loops).

Run: ``.venv/bin/python bench/bench_inprocess.py [--scenario fig6_5.yaml] [--repeat 3] [--cpu]
[--overhead] [--baseline /tmp/main] [--rounds 5]``
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def bare_loop_real_time_factor(scenario, cycles=None, clock=time.perf_counter):
    """Times real time of Servo.step + Plant.step_once for the scenario's duration."""
    from sim_bridge import Plant
    from takegaki_control.law.servo import Servo
    cycles = scenario.cycles if cycles is None else cycles
    servo = Servo(scenario.model, scenario.servo)
    with Plant(scenario.urdf_path, initial_positions=scenario.initial_positions,
               time_step_s=scenario.period_s, gravity_mps2=scenario.gravity_mps2) as plant:
        started = clock()
        for k in range(cycles):
            torque, _ = servo.step(k * scenario.period_s, plant.positions, plant.velocities)
            plant.step_once(torque)
        return cycles * scenario.period_s / (clock() - started)


def runner_own_cost_s(inprocess_runner, scenario, repeat):
    """Best CPU time per cycle of the runner's ``_loop`` with instant servo and plant, s.

    ``Servo.step`` returns one precomputed (torque, record), the plant's read one
    state and its apply nothing: what remains is what the runner adds to a cycle
    (servo times, delay, latency timing, recording, the series' assembly).
    """
    plant = inprocess_runner.Plant(scenario.plant_urdf_path, time_step_s=scenario.physics_step_s,
                                   gravity_mps2=scenario.gravity_mps2)
    try:
        plant.reset_state(scenario.initial_positions)
        io = inprocess_runner._DirectIo(plant, None, scenario.period_s, scenario.physics_step_s)
        servo = inprocess_runner.Servo(scenario.model, scenario.servo)
        state = io.read()
        result = servo.step(0.0, state[0], state[3], None)
        servo.step = lambda t_s, q, q_dot=None, measured=None: result
        io.read = lambda: state
        io.apply = lambda command: None
        best = float('inf')
        for _ in range(repeat):
            started = time.thread_time()
            inprocess_runner._loop(scenario, servo, io)
            best = min(best, time.thread_time() - started)
    finally:
        plant.close()
    return best / (scenario.cycles + 1)


def measure(root, scenario_name, repeat, cpu=False, overhead=False):
    """{'runner', 'bare'}: best times real time of each over ``repeat`` alternations.

    With ``cpu`` both loops are timed by this thread's CPU time (PyBullet DIRECT
    steps in it), which a shared machine's other processes do not inflate; the
    runner's figure then covers its whole ``_loop`` (the cycles and the assembly
    of the series after them), its wall figure only the cycles. With
    ``overhead`` also 'own_s' (:func:`runner_own_cost_s`) and 'bare_cpu_s', the
    bare loop's best CPU time per cycle.
    """
    sys.path.insert(0, root)
    from takegaki_control.resources import resolve_path
    from takegaki_control.runners import inprocess_runner
    from takegaki_control.runners.scenario import Scenario
    scenario = Scenario.from_file(resolve_path(scenario_name, 'scenarios'))
    clock = time.thread_time if cpu else time.perf_counter
    loop_cpu_s = []
    if cpu:  # the CPU time of the runner's whole _loop: the cycles and the series' assembly
        loop = inprocess_runner._loop

        def timed_loop(*args):
            started = time.thread_time()
            series = loop(*args)
            loop_cpu_s.append(time.thread_time() - started)
            return series
        inprocess_runner._loop = timed_loop
    bare_loop_real_time_factor(scenario, cycles=50)  # load the compiled kernels first
    runner, bare = [], []
    for _ in range(repeat):
        result = inprocess_runner.run_inprocess(scenario)
        runner.append(scenario.duration_s / loop_cpu_s[-1] if cpu else result.real_time_factor)
        bare.append(bare_loop_real_time_factor(scenario, clock=clock))
    figures = {'scenario': scenario.name, 'period_s': scenario.period_s,
               'cycles': scenario.cycles, 'runner': max(runner), 'bare': max(bare)}
    if overhead:
        if cpu:
            inprocess_runner._loop = loop
        figures['own_s'] = runner_own_cost_s(inprocess_runner, scenario, repeat)
        figures['bare_cpu_s'] = min(scenario.period_s / bare_loop_real_time_factor(
            scenario, clock=time.thread_time) for _ in range(repeat))
    return figures


def _worker(root, scenario_name, repeat, cpu, overhead):
    command = ([sys.executable, os.path.abspath(__file__), '--worker', root,
                '--scenario', scenario_name, '--repeat', str(repeat)]
               + (['--cpu'] if cpu else []) + (['--overhead'] if overhead else []))
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:  # e.g. --overhead against a checkout that predates it
        sys.exit(f'bench_inprocess: the worker for {root} exited with status '
                 f'{result.returncode}:\n{result.stderr.strip()[-2000:]}')
    return json.loads(result.stdout.splitlines()[-1])


def main(args=None):
    """Print the best of ``--repeat`` runs of each (medians over rounds with a baseline)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='fig6_5.yaml')
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--baseline', help='a checkout to time the same way (e.g. of main)')
    parser.add_argument('--rounds', type=int, default=5)
    parser.add_argument('--cpu', action='store_true',
                        help='time by CPU time of the thread, not wall time')
    parser.add_argument('--overhead', action='store_true',
                        help="also the runner's own CPU time per cycle (servo and plant "
                             'stood in; load-robust)')
    parser.add_argument('--worker', help=argparse.SUPPRESS)
    arguments = parser.parse_args(args)
    options = (arguments.scenario, arguments.repeat, arguments.cpu, arguments.overhead)
    if arguments.worker:
        print(json.dumps(measure(arguments.worker, *options)))
        return 0
    print(f'load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs')
    if not arguments.baseline:
        runs = {'this': [measure(HERE, *options)]}
    else:
        runs = {'this': [], 'baseline': []}
        for _ in range(arguments.rounds):
            runs['this'].append(_worker(HERE, *options))
            runs['baseline'].append(_worker(arguments.baseline, *options))
    print(f'load average after: {os.getloadavg()[0]:.2f}')
    first = runs['this'][0]
    print(f'{first["scenario"]}: period {first["period_s"] * 1e3:g} ms, {first["cycles"]} cycles'
          f' ({"CPU" if arguments.cpu else "wall"} time)')
    for checkout, rounds in runs.items():
        runner = statistics.median(r['runner'] for r in rounds)
        bare = statistics.median(r['bare'] for r in rounds)
        ratio = statistics.median(r['runner'] / r['bare'] for r in rounds)
        print(f'  {checkout:>8}: runner {runner:6.1f}x real time, bare loop {bare:6.1f}x, '
              f'runner / bare loop speed {ratio:.2f}')
        if arguments.overhead:
            own_us = statistics.median(r['own_s'] for r in rounds) * 1e6
            bare_us = statistics.median(r['bare_cpu_s'] for r in rounds) * 1e6
            print(f"  {'':>8}  runner's own work {own_us:.2f} us/cycle (CPU), bare loop "
                  f'{bare_us:.1f} us/cycle: implied speed {bare_us / (bare_us + own_us):.3f}')
    if arguments.baseline:
        for name in ('runner', 'bare'):
            speedup = statistics.median(t[name] / b[name]
                                        for t, b in zip(runs['this'], runs['baseline']))
            print(f'  {name}: this / baseline speed {speedup:.2f} (median of rounds)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
