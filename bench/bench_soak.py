"""Benchmark: memory of the node processes over a long lock-step run (SPEC §4 soak).

Runs ``takegaki run`` (lock-step over ROS: bridge, servo and recorder as
separate processes on a private ``ROS_DOMAIN_ID`` with localhost discovery) on
a shipped scenario stretched to ``--sim-seconds`` of simulated time, samples
the resident set size (``VmRSS`` of ``/proc/<pid>/status``) of each node
process every ``--sample-s`` of wall time, and prints per process the RSS
after the warm-up and before the shutdown and the least-squares growth rate
between them, in KiB per minute. Goal (SPEC §4): a 10-minute soak without memory
growth, i.e. rates within the noise of a few tens of KiB per minute.

Run: ``.venv/bin/python bench/bench_soak.py [--sim-seconds 270] [--scenario fig6_5.yaml]
[--sample-s 5] [--warmup-s 60] [--shutdown-s 15]``
"""

import argparse
import os
import subprocess
import sys
import tempfile
import time

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402
from proc_stats import node_processes  # noqa: E402
from takegaki_control.resources import resolve_path  # noqa: E402
import yaml  # noqa: E402

ROLES = {'servo': 'servo_node', 'bridge': 'bridge_node', 'recorder': 'recorder_node'}


def resident_mib(pid):
    """Return the resident set size (VmRSS) of ``pid`` in MiB, or None once it is gone."""
    try:
        with open(f'/proc/{pid}/status') as stream:
            for line in stream:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def main(args=None):
    """Run the soak and print the memory figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scenario', default='fig6_5.yaml')
    parser.add_argument('--sim-seconds', type=float, default=270.0,
                        help='simulated duration, s (about 10 min of wall time at 0.45x)')
    parser.add_argument('--sample-s', type=float, default=5.0, help='sampling period, s')
    parser.add_argument('--warmup-s', type=float, default=60.0,
                        help='wall time left out of the growth fit at the start, s')
    parser.add_argument('--shutdown-s', type=float, default=15.0,
                        help='wall time left out at the end (the runner stopping the nodes), s')
    arguments = parser.parse_args(args)
    with open(resolve_path(arguments.scenario, 'scenarios', field='scenario')) as stream:
        scenario = yaml.safe_load(stream)
    scenario['duration_s'] = arguments.sim_seconds
    scenario.pop('compare', None)
    scenario.pop('pass_criteria', None)
    work = tempfile.mkdtemp(prefix='bench_soak_')
    path = os.path.join(work, 'soak.yaml')
    with open(path, 'w') as stream:
        yaml.safe_dump(scenario, stream)
    out_dir = os.path.join(work, 'run')
    command = [sys.executable, '-m', 'takegaki_control.cli', 'run', path, '--out', out_dir]
    print(f'bench_soak: {arguments.scenario} for {arguments.sim_seconds:g} s of sim time, '
          f'lock-step over ROS, {os.cpu_count()} CPUs; output in {out_dir}', flush=True)
    started = time.monotonic()
    samples = {role: [] for role in ROLES}
    with open(os.path.join(work, 'run.log'), 'w') as log:
        runner = subprocess.Popen(command, cwd=ROOT, stdout=log, stderr=subprocess.STDOUT)
        pids = {}
        while runner.poll() is None:
            time.sleep(arguments.sample_s)
            pids.update(node_processes(out_dir, ROLES))
            elapsed = time.monotonic() - started
            for role, pid in pids.items():
                rss = resident_mib(pid)
                if rss is not None:
                    samples[role].append((elapsed, rss))
    wall_s = time.monotonic() - started
    print(f'run exited {runner.returncode} after {wall_s:.0f} s of wall time')
    for role, points in samples.items():
        points = np.array(points)
        window = (arguments.warmup_s, wall_s - arguments.shutdown_s)
        late = (points[(points[:, 0] >= window[0]) & (points[:, 0] <= window[1])]
                if len(points) else points)
        if len(late) < 3:
            print(f'  {role:>8}: too few samples after the warm-up')
            continue
        rate = np.polyfit(late[:, 0] / 60.0, late[:, 1], 1)[0]
        print(f'  {role:>8}: RSS {late[0, 1]:7.1f} MiB after warm-up, '
              f'{late[-1, 1]:7.1f} MiB before the shutdown, max {points[:, 1].max():7.1f}; '
              f'growth {rate * 1024:+8.1f} KiB/min over {(late[-1, 0] - late[0, 0]) / 60:.1f} min')
    return runner.returncode


if __name__ == '__main__':
    sys.exit(main())
