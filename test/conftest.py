"""Shared test fixtures: the shipped arms and a PyBullet reference of any URDF."""

import os
import sys
import time

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('MPLBACKEND', 'Agg')

#: The ``ROS_DOMAIN_ID`` range of each DDS test file, disjoint and within 0-101 (above
#: ~101 the middleware's ports fall into Linux's ephemeral port range). A file takes its
#: domains as ``domain_range(__file__)[i]``, so it cannot leave its range without an
#: IndexError. ``takegaki run`` picks from ``runners.domains.DOMAIN_ID_POOL`` (79-101);
#: CONTRIBUTING.md shows this table and test_ros_domains.py checks both.
TEST_DOMAINS = {
    'test_fig7_cup_ros.py': range(0, 1),
    'test_install.py': range(1, 5),
    'test_node_runtime.py': range(5, 8),
    'test_rosbag2_writer.py': range(8, 10),
    'test_rosbag2_reader.py': range(10, 11),
    'test_gain_certificates.py': range(11, 12),
    'test_servo_node.py': range(12, 32),
    'test_recorder_node.py': range(32, 38),
    'test_bridge_node.py': range(38, 59),
    'test_launch.py': range(59, 60),
    'test_servo_node_safety.py': range(60, 62),
    'test_cli.py': range(62, 67),
    'test_ros_runner.py': range(67, 74),
    'test_fig7_ros.py': range(74, 79),
}


#: Wall time a service call waits for its answer before sending the request again, s.
SERVICE_RESEND_S = 2.0


def call_until_answered(executor, client, request, timeout_s, check=None):
    """Call ``client`` until an answer comes; return it, or None after ``timeout_s``.

    ``service_is_ready`` only says that the client has discovered the server.
    A Fast DDS server that has not yet matched the client's reply reader within
    100 ms of taking a request drops the reply (on a loaded machine discovery
    can take longer), and the call never completes. The request is sent again
    every :data:`SERVICE_RESEND_S`, so use this only for idempotent requests
    (e.g. a set that is refused).

    Args:
        executor: Spins the client's node.
        client: An rclpy service client.
        request: The request.
        timeout_s: Longest total wait, s.
        check: Called while waiting (e.g. to fail if the server process exited).
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        future = client.call_async(request)
        resend_at = min(deadline, time.monotonic() + SERVICE_RESEND_S)
        while not future.done() and time.monotonic() < resend_at:
            if check is not None:
                check()
            executor.spin_once(timeout_sec=0.02)
        if future.done():
            return future.result()
        client.remove_pending_request(future)
    return None


def shipped_scenario(name, overrides=None):
    """The shipped scenario ``config/scenarios/<name>.yaml``, with ``overrides`` if given."""
    from takegaki_control.runners.scenario import Scenario
    scenario = Scenario.from_file(os.path.join(ROOT, 'config', 'scenarios', f'{name}.yaml'))
    return scenario if overrides is None else scenario.variant(overrides)


def inprocess_metrics(scenario):
    """(series, metrics) of an in-process run of ``scenario``."""
    from takegaki_control.analysis.metrics import compute_metrics
    from takegaki_control.runners.inprocess_runner import run_inprocess
    series = run_inprocess(scenario).series
    return series, compute_metrics(series, scenario.analysis['tolerance'])


def matrix_exponential(matrix):
    """exp(``matrix``) by scaling and squaring (Taylor series to order 24 of matrix / 2^10).

    Used to sample a continuous linear system: exp([[A, B], [0, 0]] P) holds the
    zero-order-hold transition and input matrices of period P.
    """
    scaled = np.asarray(matrix, dtype=float) / 2 ** 10
    result, term = np.eye(len(scaled)), np.eye(len(scaled))
    for order in range(1, 25):
        term = term @ scaled / order
        result = result + term
    for _ in range(10):
        result = result @ result
    return result


def domain_range(path):
    """The ``ROS_DOMAIN_ID`` range owned by the test file at ``path`` (see TEST_DOMAINS)."""
    return TEST_DOMAINS[os.path.basename(path)]


SI_URDF = os.path.join(ROOT, 'config', 'urdf', 'si_4dof.urdf')
ARM6_URDF = os.path.join(ROOT, 'config', 'urdf', 'arm_6dof.urdf')
CRANK_URDF = os.path.join(ROOT, 'config', 'urdf', 'crank.urdf')


class PyBulletReference:
    """Gravity, Jacobian, mass matrix and link poses of a URDF from PyBullet.

    Args:
        urdf_path: The URDF to load (fixed base, inertias from the file).
        gravity_world: Gravity vector, m/s^2.
    """

    def __init__(self, urdf_path, gravity_world=(0.0, 0.0, -9.8)):
        """Load the URDF in a private DIRECT client."""
        import pybullet
        self.p = pybullet
        self.client = pybullet.connect(pybullet.DIRECT)
        pybullet.setGravity(*gravity_world, physicsClientId=self.client)
        self.body = pybullet.loadURDF(urdf_path, useFixedBase=True,
                                      flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
                                      physicsClientId=self.client)
        count = pybullet.getNumJoints(self.body, physicsClientId=self.client)
        infos = [pybullet.getJointInfo(self.body, i, physicsClientId=self.client)
                 for i in range(count)]
        self.movable = [i for i, info in enumerate(infos) if info[2] != pybullet.JOINT_FIXED]
        self.joint_names = [infos[i][1].decode() for i in self.movable]
        self.link_index = {info[12].decode(): i for i, info in enumerate(infos)}

    def set_q(self, q):
        """Reset every movable joint to ``q`` (PyBullet joint order)."""
        for index, value in zip(self.movable, q):
            self.p.resetJointState(self.body, index, float(value), physicsClientId=self.client)

    def gravity(self, q):
        """Inverse dynamics at zero velocity and acceleration."""
        zeros = [0.0] * len(q)
        return np.array(self.p.calculateInverseDynamics(
            self.body, [float(v) for v in q], zeros, zeros, physicsClientId=self.client))

    def jacobian(self, q, link):
        """(6 x n) Jacobian of a link frame origin, linear rows first."""
        self.set_q(q)
        zeros = [0.0] * len(q)
        # PyBullet 3.2.7 takes this point in the URDF link frame (not about the
        # centre of mass, unlike constraint frames): [0, 0, 0] is the frame origin.
        linear, angular = self.p.calculateJacobian(
            self.body, self.link_index[link], [0.0, 0.0, 0.0], [float(v) for v in q], zeros,
            zeros, physicsClientId=self.client)
        return np.vstack([linear, angular])

    def mass_matrix(self, q):
        """Joint-space inertia matrix."""
        return np.array(self.p.calculateMassMatrix(self.body, [float(v) for v in q],
                                                   physicsClientId=self.client))

    def link_pose(self, q, link):
        """World position and 3x3 rotation of a link frame."""
        self.set_q(q)
        state = self.p.getLinkState(self.body, self.link_index[link],
                                    computeForwardKinematics=True, physicsClientId=self.client)
        rotation = np.array(self.p.getMatrixFromQuaternion(state[5])).reshape(3, 3)
        return np.array(state[4]), rotation

    def close(self):
        """Disconnect the client."""
        self.p.disconnect(physicsClientId=self.client)


@pytest.fixture
def pybullet_reference():
    """Factory of PyBulletReference objects, disconnected after the test."""
    made = []

    def make(urdf_path, **kwargs):
        reference = PyBulletReference(urdf_path, **kwargs)
        made.append(reference)
        return reference

    yield make
    for reference in made:
        reference.close()
