"""Benchmark peer: a bare rclpy echo of ``/joint_states`` to ``/joint_commands``.

The least a servo node can do: each JointState is answered by a JointState
with the same names, ``effort`` = zeros and the state's ``header.stamp``. It
uses the servo node's QoS profiles and its spin loop (both from
``takegaki_control.ros.node_runtime``, so the two cannot drift: the default
executor spun one callback at a time, signals setting a flag), so the servo
node's extra round trip is its own work.

Run (started by ``bench/bench_servo_roundtrip.py``)::

    ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS_DOMAIN_ID=99 \
        .venv/bin/python bench/echo_node.py [--lockstep] [--realtime-priority N] \
        [--cpu-affinity CPU ...]
"""

import argparse
import array
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.signals import SignalHandlerOptions  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from takegaki_control.ros.node_runtime import (LATEST_QOS, LATEST_RELIABLE_QOS,  # noqa: E402
                                               RELIABLE_QOS, spin_node, StopRequest,
                                               take_realtime_settings)

#: As the servo node's spin loop.


class EchoNode(Node):
    """Answers every ``joint_states`` message with zero efforts on ``joint_commands``.

    Args:
        lockstep: The servo node's lock-step QoS (reliable, depth 10) rather than
            its real-time one (best-effort state, reliable keep-last-1 output).
    """

    def __init__(self, lockstep=False):
        super().__init__('echo')
        state_qos = RELIABLE_QOS if lockstep else LATEST_QOS
        output_qos = RELIABLE_QOS if lockstep else LATEST_RELIABLE_QOS
        self._answer = JointState()
        self._names = None
        self._publisher = self.create_publisher(JointState, 'joint_commands', output_qos)
        self.create_subscription(JointState, 'joint_states', self._on_joint_state, state_qos)

    def _on_joint_state(self, msg):
        answer = self._answer
        if msg.name != self._names:
            self._names = list(msg.name)
            answer.name = self._names
            answer.effort = array.array('d', bytes(8 * len(self._names)))
        answer.header.stamp = msg.header.stamp
        self._publisher.publish(answer)


def main(args=None):
    """Run the echo until SIGINT or SIGTERM; return 0."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--lockstep', action='store_true',
                        help="the servo node's lock-step QoS (reliable, depth 10)")
    parser.add_argument('--realtime-priority', type=int, default=0,
                        help="the servo node's realtime_priority (SCHED_FIFO, 0 = off)")
    parser.add_argument('--cpu-affinity', type=int, nargs='+', default=[], metavar='CPU',
                        help="the servo node's cpu_affinity (default: any CPU)")
    arguments, ros_args = parser.parse_known_args(args)
    stop = StopRequest()
    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)
    node = EchoNode(lockstep=arguments.lockstep)
    take_realtime_settings(node, arguments.realtime_priority, -1,  # the bridge's holds for all
                           arguments.cpu_affinity)
    spin_node(node, stop)
    return 0


if __name__ == '__main__':
    sys.exit(main())
