"""Benchmark: the whole runtime (bridge + servo + recorder) against an echo, same run.

Each peer is a real-time run at ``--rate-hz`` for ``--seconds`` of wall time
(with ``--lockstep``: a lock-step run of ``--seconds`` of simulated time),
one after the other, each in a worker process of its own:

(a) ``echo``: the bridge with ``bench/echo_node.py`` answering its states
    (zero efforts, the servo's real-time QoS and spin loop) and a recorder of
    ``/diagnostics`` only: the least a control loop over these nodes costs;
(b) ``runtime``: ``run_ros(realtime=True)`` of this tree on ``--scenario``
    (bridge, servo and recorder as ``takegaki run --realtime`` starts them);
(c) ``--against DIR`` (optional): the same run from another checkout (e.g.
    ``git worktree add --detach /tmp/base main``): its runner, nodes and
    recorder, on the same machine minutes apart;
(d) ``--default-scheduler`` (optional): (b) with ``realtime_priority`` 0:
    every node on the default scheduler, no CPU wake-up latency request.

In real time the bridge, the servo and the echo run under SCHED_FIFO at
``--realtime-priority`` (default: the runner's, 50; 0 = the default
scheduler), the bridge and the servo hold ``cpu_dma_latency_us`` 0 (idle
CPUs poll) and run pinned to a CPU each (the echo on the servo's) as
``takegaki run --realtime`` does; where the process may not, the nodes say
so in their logs.

Figures per peer, all from the bridge's own ``/diagnostics`` in the bag (its
``latency_samples_us``, wall clock from publishing a state to taking the
answer, and its counters): p50/p99/max state-to-command latency, the
fraction of states answered, missed steps (real-time ticks that came too
late) and late commands as fractions of the steps, the lag behind the wall
clock at the end, and the CPU of each node process (``/proc/<pid>/stat``
user + system over the stepping window, in cores, and per step achieved). Then the ratios of each
run to the echo of the same round (p50, p99, missed). ``--busy N`` adds N
busy-looping processes for the whole round (the issue's "one more busy
process"). Goal (issue 12): at 1 kHz over 60 s with bridge + servo +
recorder, p99 < 1 ms and < 0.1 % missed steps.

With ``--lockstep`` the figure is the speed: simulated over wall time of
the bridge's stepping (its last ``/diagnostics``: ``sim_time_s`` /
``wall_time_s``, as ``metrics.json``'s ``ros.real_time_factor``), the CPU
per step of each node, and each run's speed over the echo's. Goal (issue
12): fig6_5 in lock-step at 1 kHz at least 1.5 x real time.

Every DDS process runs with ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, on
domains 96-98; run it inside ``/work/tools/isolated`` on a shared machine.

Run: ``.venv/bin/python bench/bench_realtime.py [--seconds 60] [--rate-hz 1000]
[--scenario fig6_5.yaml] [--against DIR] [--repeat 1] [--busy 0] [--lockstep]``
"""

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import threading
import time

from proc_stats import node_processes, process_cpu_s

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: Node process role -> what its command line contains.
ROLES = {'bridge': 'bridge_node', 'servo': 'servo_node', 'recorder': 'recorder_node',
         'echo': 'echo_node.py'}
DOMAINS = {'echo': 96, 'runtime': 97, 'against': 98, 'default': 95}
SAMPLE_PERIOD_S = 0.25
#: Wall time left out of the CPU window after stepping starts, s (the first cycles).
CPU_WARMUP_S = 1.0
#: What the bridge logs when it starts stepping.
STEPPING_LINE = ': stepping'


class CpuSampler:
    """Samples the CPU time of the node processes of one run while its bridge steps.

    Args:
        marker: A string in the node processes' command lines (the run's directory).
        bridge_log: The bridge's log; the window opens ``CPU_WARMUP_S`` after it
            says ``stepping`` and closes at the last sample before a node is gone.
    """

    def __init__(self, marker, bridge_log):
        self.marker = marker
        self.bridge_log = bridge_log
        self.first, self.last = {}, {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        """Start sampling in a thread."""
        self._thread.start()

    def stop(self):
        """Stop sampling; return role -> CPU in cores over the window (NaN if unknown)."""
        self._stop.set()
        self._thread.join(timeout=5.0)
        result = {}
        for role, (t0, cpu0) in self.first.items():
            t1, cpu1 = self.last.get(role, (t0, cpu0))
            result[role] = (cpu1 - cpu0) / (t1 - t0) if t1 > t0 else math.nan
        return result

    def _stepping_since(self):
        try:
            with open(self.bridge_log, encoding='utf-8', errors='replace') as stream:
                return STEPPING_LINE in stream.read()
        except OSError:
            return False

    def _run(self):
        pids, stepping_s = {}, None
        while not self._stop.wait(SAMPLE_PERIOD_S):
            if stepping_s is None:
                pids.update(node_processes(self.marker, ROLES))
                if self._stepping_since():
                    stepping_s = time.monotonic()
                continue
            if time.monotonic() - stepping_s < CPU_WARMUP_S:
                continue
            now = time.monotonic()
            samples = {role: process_cpu_s(pid) for role, pid in pids.items()}
            if any(math.isnan(cpu) for cpu in samples.values()):
                return  # a node is gone: the window closed at the previous sample
            for role, cpu in samples.items():
                self.first.setdefault(role, (now, cpu))
                self.last[role] = (now, cpu)


def bridge_figures(bag_dir, rate_hz):
    """The bridge's figures of a run, from its ``/diagnostics`` in the bag.

    Returns:
        dict: latency_ms (p50, p99, max), answered and missed/late fractions,
        steps, lag at the end, s.
    """
    sys.path.insert(0, ROOT)
    import numpy as np
    from takegaki_control.bag import read_bag
    from takegaki_control.ros.wire import diagnostic_values, KEY_LATENCY_SAMPLES

    latency_us, last = {}, {}
    for _, _, message in read_bag(bag_dir, topics=['/diagnostics']):
        for status in message.status:
            if status.name not in ('bridge: simulation', 'bridge'):
                continue
            values = diagnostic_values(status)
            for entry in values.get(KEY_LATENCY_SAMPLES, '').split():
                step, _, value = entry.partition(':')
                latency_us[int(step)] = float(value)
            last = values
    steps = int(last.get('step', 0))
    wall_s, sim_s = float(last.get('wall_time_s', 'nan')), float(last.get('sim_time_s', 'nan'))
    samples = np.array(sorted(latency_us.values())) / 1e3
    figures = {'steps': steps, 'answered_samples': len(latency_us),
               'answered_fraction': len(latency_us) / (steps + 1) if steps else math.nan,
               'missed_steps': int(last.get('missed_cycles', 0)),
               'late_commands': int(last.get('late_commands', 0)),
               'lag_s': float(last.get('sim_lag_s', 'nan')),
               'rate_hz': rate_hz,
               'real_time_factor': sim_s / wall_s if wall_s > 0 else math.nan}
    figures['missed_fraction'] = figures['missed_steps'] / steps if steps else math.nan
    figures['late_fraction'] = figures['late_commands'] / steps if steps else math.nan
    if samples.size:
        figures['latency_ms'] = {'p50': float(np.percentile(samples, 50)),
                                 'p99': float(np.percentile(samples, 99)),
                                 'max': float(samples.max())}
    else:
        figures['latency_ms'] = dict.fromkeys(('p50', 'p99', 'max'), math.nan)
    return figures


# -- workers (one process per peer, importing the tree it measures) -------------------------

def _scenario(name, seconds, rate_hz):
    from takegaki_control.resources import resolve_path
    from takegaki_control.runners.scenario import Scenario
    path = resolve_path(name, 'scenarios', field='scenario')
    return Scenario.from_file(path).variant(
        {'duration_s': float(seconds), 'period_s': 1.0 / rate_hz}, name='bench_realtime')


def _priority_option(arguments):
    """``realtime_priority`` as a keyword, only when given (an --against tree may predate it)."""
    if arguments.realtime_priority is None:
        return {}
    return {'realtime_priority': arguments.realtime_priority}


def worker_runtime(arguments):
    """Peer (b)/(c): ``run_ros`` of the tree on ``sys.path[0]``."""
    from takegaki_control.runners.ros_runner import run_ros
    scenario = _scenario(arguments.scenario, arguments.seconds, arguments.rate_hz)
    run_ros(scenario, arguments.out, realtime=not arguments.lockstep,
            domain_id=arguments.domain, **_priority_option(arguments))


def worker_echo(arguments):
    """Peer (a): bridge + echo + a recorder of ``/diagnostics`` (this tree's nodes)."""
    from takegaki_control.runners import processes
    from takegaki_control.runners.ros_parameters import node_parameters, write_params_file
    scenario = _scenario(arguments.scenario, arguments.seconds, arguments.rate_hz)
    out = arguments.out
    os.makedirs(os.path.join(out, 'logs'), exist_ok=True)
    realtime = not arguments.lockstep
    parameters = node_parameters(scenario, os.path.join(out, 'bag'), realtime=realtime,
                                 **_priority_option(arguments))
    parameters['bridge']['wait_for_subscribers'] = 1
    parameters['recorder']['topics'] = ['/diagnostics']
    params_path = write_params_file(os.path.join(out, 'params.yaml'), parameters)
    profile = processes.write_fastdds_profile(os.path.join(out, 'fastdds.xml'))
    environment = processes.node_environment(arguments.domain, fastdds_profile=profile)
    servo = parameters['servo']  # the echo takes the servo's real-time settings
    echo = [sys.executable, os.path.join(ROOT, 'bench', 'echo_node.py'),
            '--realtime-priority', str(servo.get('realtime_priority', 0))]
    if servo.get('cpu_affinity'):
        echo += ['--cpu-affinity', *map(str, servo['cpu_affinity'])]
    if not realtime:
        echo.append('--lockstep')
    commands = {'recorder': processes.node_command('recorder'), 'echo': echo,
                'bridge': processes.node_command('bridge')}
    nodes = {}
    try:
        for name in ('recorder', 'echo', 'bridge'):
            niceness = processes_niceness(name) if realtime else 0
            nodes[name] = processes.NodeProcess(
                name, commands[name], params_path, environment,
                os.path.join(out, 'logs', f'{name}.log'), niceness=niceness)
        code = nodes['bridge'].wait(60.0 + (2 if realtime else 20) * arguments.seconds)
        if code != 0:
            raise nodes['bridge'].error(f'exited with status {code}')
        time.sleep(0.5)
    finally:
        for name in ('echo', 'recorder'):
            if name in nodes:
                nodes[name].stop()
        for node in nodes.values():
            node.close()


def processes_niceness(name):
    """The runner's real-time niceness of node ``name`` (the echo as the servo)."""
    from takegaki_control.runners.ros_runner import REALTIME_NICENESS
    return REALTIME_NICENESS.get('servo' if name == 'echo' else name, 0)


def run_worker(kind, tree, out, domain, arguments, realtime_priority=None):
    """Run one peer in a worker process; return its figures and CPU per node."""
    command = [sys.executable, os.path.abspath(__file__), '--worker', kind, '--tree', tree,
               '--out', out, '--domain', str(domain), '--seconds', str(arguments.seconds),
               '--rate-hz', str(arguments.rate_hz), '--scenario', arguments.scenario]
    if realtime_priority is not None:
        command += ['--realtime-priority', str(realtime_priority)]
    if arguments.lockstep:
        command.append('--lockstep')
    sampler = CpuSampler(out, os.path.join(out, 'logs', 'bridge.log'))
    sampler.start()
    environment = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [tree] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    with open(os.path.join(os.path.dirname(out), f'{os.path.basename(out)}.log'), 'w') as log:
        code = subprocess.call(command, stdout=log, stderr=subprocess.STDOUT, env=environment)
    cpu = sampler.stop()
    if code != 0:
        return {'error': f'worker exited {code} (log {log.name})', 'cpu': cpu}
    figures = bridge_figures(os.path.join(out, 'bag'), arguments.rate_hz)
    figures['cpu'] = cpu
    return figures


# -- report ---------------------------------------------------------------------------------

def _ratio(a, b):
    return a / b if b and math.isfinite(a) and math.isfinite(b) else math.nan


def report_peer(label, figures):
    """Print one peer's line."""
    if 'error' in figures:
        print(f'  {label:>10}: {figures["error"]}')
        return
    latency = figures['latency_ms']
    # CPU per step: cores over the achieved step rate (steps per wall second).
    rate = (figures['steps'] / (figures['steps'] / figures['rate_hz'] + figures['lag_s'])
            if figures['steps'] and math.isfinite(figures['lag_s']) else math.nan)
    cpu = ', '.join(f'{role} {cores:.2f} ({1e6 * cores / rate:.0f} us/step)'
                    for role, cores in sorted(figures['cpu'].items()))
    print(f'  {label:>10}: latency p50 {latency["p50"]:.3f} ms, p99 {latency["p99"]:.3f} ms, '
          f'max {latency["max"]:.2f} ms; answered {100 * figures["answered_fraction"]:.2f} % '
          f'of {figures["steps"] + 1} states; missed {figures["missed_steps"]} steps '
          f'({100 * figures["missed_fraction"]:.3f} %), late {figures["late_commands"]} '
          f'({100 * figures["late_fraction"]:.3f} %); lag {figures["lag_s"]:.3f} s; '
          f'CPU (cores) {cpu}')


def report_lockstep_peer(label, figures):
    """Print one lock-step peer's line: speed and CPU per step."""
    if 'error' in figures:
        print(f'  {label:>10}: {figures["error"]}')
        return
    factor = figures['real_time_factor']
    rate = factor * figures['rate_hz']
    cpu = ', '.join(f'{role} {cores:.2f} ({1e6 * cores / rate:.0f} us/step)'
                    for role, cores in sorted(figures['cpu'].items()))
    print(f'  {label:>10}: {factor:.3f} x real time ({rate:.0f} steps/s, '
          f'{figures["steps"] + 1} states, answered {100 * figures["answered_fraction"]:.2f} %); '
          f'CPU (cores) {cpu}')


def report_lockstep_ratio(label, figures, echo):
    """Print a lock-step peer's speed over the echo's, and the issue 12 goal verdict."""
    if 'error' in figures or 'error' in echo:
        return
    factor = figures['real_time_factor']
    print(f'  {label:>10} / echo: speed x{_ratio(factor, echo["real_time_factor"]):.2f}; '
          f'goal (>= 1.5 x real time): {"met" if factor >= 1.5 else "NOT met"}')


def report_ratios(label, figures, echo):
    """Print a peer's ratios to the echo of the same round."""
    if 'error' in figures or 'error' in echo:
        return
    p50 = _ratio(figures['latency_ms']['p50'], echo['latency_ms']['p50'])
    p99 = _ratio(figures['latency_ms']['p99'], echo['latency_ms']['p99'])
    missed = _ratio(figures['missed_fraction'], echo['missed_fraction'])
    print(f'  {label:>10} / echo: p50 x{p50:.2f}, p99 x{p99:.2f}, missed x{missed:.2f}')


def report_goal(label, figures):
    """Print the issue 12 goal verdict for one runtime run."""
    if 'error' in figures:
        return
    p99_ms = figures['latency_ms']['p99']
    missed = figures['missed_fraction']
    met = p99_ms < 1.0 and missed < 1e-3
    print(f'  {label:>10} goal (p99 < 1 ms, missed < 0.1 %): {"met" if met else "NOT met"} '
          f'(p99 {p99_ms:.3f} ms, missed {100 * missed:.3f} %)')


def main(args=None):
    """Run the rounds and print the figures (or one worker, with --worker)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='wall time per run, s')
    parser.add_argument('--rate-hz', type=float, default=1000.0, help='servo rate, Hz')
    parser.add_argument('--scenario', default='fig6_5.yaml')
    parser.add_argument('--against', default=None,
                        help='another checkout whose runtime runs as a third peer')
    parser.add_argument('--repeat', type=int, default=1, help='rounds')
    parser.add_argument('--busy', type=int, default=0,
                        help='busy-looping processes running through each round')
    parser.add_argument('--lockstep', action='store_true',
                        help='lock-step runs of --seconds simulated time: the speed')
    parser.add_argument('--realtime-priority', type=int, default=None,
                        help='real time: SCHED_FIFO priority of bridge, servo and echo '
                        "(default: the runner's; 0 = the default scheduler)")
    parser.add_argument('--default-scheduler', action='store_true',
                        help="a further peer: this tree's runtime with realtime_priority 0")
    parser.add_argument('--json', default=None, help='also write the figures to this file')
    parser.add_argument('--worker', choices=('echo', 'runtime'), help=argparse.SUPPRESS)
    parser.add_argument('--tree', default=ROOT, help=argparse.SUPPRESS)
    parser.add_argument('--out', help=argparse.SUPPRESS)
    parser.add_argument('--domain', type=int, help=argparse.SUPPRESS)
    arguments = parser.parse_args(args)
    if arguments.worker:
        sys.path.insert(0, os.path.abspath(arguments.tree))
        (worker_echo if arguments.worker == 'echo' else worker_runtime)(arguments)
        return 0
    peers = [('echo', ROOT), ('runtime', ROOT)]
    if arguments.default_scheduler:
        peers.append(('default', ROOT))
    if arguments.against:
        peers.append(('against', os.path.abspath(arguments.against)))
    work = tempfile.mkdtemp(prefix='bench_realtime_')
    mode = 'lock-step' if arguments.lockstep else 'real time'
    print(f'bench_realtime: {arguments.scenario} in {mode} at {arguments.rate_hz:g} Hz for '
          f'{arguments.seconds:g} s per run, {os.cpu_count()} CPUs, {arguments.busy} busy '
          f'process(es), load {os.getloadavg()[0]:.1f}; runtime = {ROOT}'
          + (f', against = {peers[-1][1]}' if arguments.against else '')
          + (f', realtime_priority {arguments.realtime_priority}'
             if arguments.realtime_priority is not None else '') + f'; output {work}',
          flush=True)
    rounds = []
    for index in range(arguments.repeat):
        busy = [subprocess.Popen([sys.executable, '-c', 'while True: pass'])
                for _ in range(arguments.busy)]
        try:
            results = {}
            for label, tree in peers:
                kind = 'echo' if label == 'echo' else 'runtime'
                out = os.path.join(work, f'{index}_{label}')
                priority = 0 if label == 'default' else arguments.realtime_priority
                results[label] = run_worker(kind, tree, out, DOMAINS[label], arguments,
                                            priority)
        finally:
            for process in busy:
                process.kill()
                process.wait()
        print(f'round {index + 1}:')
        for label, _ in peers:
            (report_lockstep_peer if arguments.lockstep else report_peer)(label, results[label])
        for label, _ in peers[1:]:
            if arguments.lockstep:
                report_lockstep_ratio(label, results[label], results['echo'])
            else:
                report_ratios(label, results[label], results['echo'])
                report_goal(label, results[label])
        rounds.append(results)
    if arguments.json:
        with open(arguments.json, 'w') as stream:
            json.dump(rounds, stream, indent=2)
    return 0


if __name__ == '__main__':
    sys.exit(main())
