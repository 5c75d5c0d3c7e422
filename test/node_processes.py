"""Start a package node as a subprocess on a private ROS domain, and collect its exit.

Also :func:`ros_node`, the tests' own rclpy node on such a domain.
"""

import contextlib
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: Highest ROS_DOMAIN_ID a test may use (above, DDS ports meet Linux's ephemeral ports).
MAX_TEST_DOMAIN_ID = 101


def node_environment(domain_id):
    """Environment of a node process: private domain, localhost discovery, this checkout.

    Raises:
        ValueError: ``domain_id`` is not in 0-101 (the tests' domains, conftest.TEST_DOMAINS).
    """
    if not 0 <= int(domain_id) <= MAX_TEST_DOMAIN_ID:
        raise ValueError(f'ROS_DOMAIN_ID {domain_id}: tests use 0-{MAX_TEST_DOMAIN_ID}')
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONPATH'] = os.pathsep.join(p for p in (REPO, env.get('PYTHONPATH')) if p)
    env['PYTHONUNBUFFERED'] = '1'
    return env


def start_node(module, tmp_path, domain_id, *params):
    """Start ``python -m <module> --ros-args -p <param> ...``; stderr goes to a file."""
    name = module.rsplit('.', 1)[-1]
    stderr = open(tmp_path / f'{name}_{domain_id}.stderr', 'w+')
    command = [sys.executable, '-m', module, '--ros-args']
    for param in params:
        command += ['-p', param]
    process = subprocess.Popen(command, cwd=REPO, env=node_environment(domain_id),
                               stdout=subprocess.DEVNULL, stderr=stderr)
    process.stderr_file = stderr
    return process


def finish(process, timeout_s):
    """Wait for the process to exit (kill it after ``timeout_s``); return (exit code, stderr)."""
    try:
        code = process.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        raise
    process.stderr_file.seek(0)
    text = process.stderr_file.read()
    process.stderr_file.close()
    return code, text


def stop(process):
    """Kill ``process`` if it still runs, and reap it (a test's ``finally``)."""
    if process.poll() is None:
        process.kill()
        process.communicate()


@contextlib.contextmanager
def ros_node(domain_id, name=None):
    """A private rclpy context on ``domain_id`` with one node and a single-threaded executor.

    Yields:
        (node, executor): The node (named ``name``, default ``test_node_<domain_id>``),
        already added to the executor; both are shut down on exit.
    """
    import rclpy  # here: the subprocess helpers above run without ROS
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id,
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(name or f'test_node_{domain_id}', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown(timeout_sec=0.0)
        node.destroy_node()
        context.try_shutdown()
