"""The grip force on the crank's handle as a ROS message: simulation ground truth (issue 10).

The bridge publishes, with every crank state, the force the grip constraint
between hand and handle applied in the last physics step
(:func:`sim_bridge.crank_probe.handle_force_n`, the in-process runner's
``handle_force_n`` column) as a ``geometry_msgs/WrenchStamped`` on
:data:`takegaki_control.ros.wire.CRANK_GRIP_WRENCH`, stamped t_k like the
state of step k, frame :data:`takegaki_control.ros.wire.GRIP_WRENCH_FRAME`.
Only ``wrench.force`` is filled (N); ``wrench.torque`` stays zero (the grip
moments are not reported). No servo reads it: the thesis's arm had no force
sensor; it is there for the recorder, so a run over ROS gives the
experiment's handle-force metrics as a run in process does.
"""

from geometry_msgs.msg import WrenchStamped
from sim_bridge.crank_probe import handle_force_n
from takegaki_control.ros import wire


class GripWrenchPublisher:
    """Publishes the crank grip's constraint force of the current step.

    Args:
        node: The bridge node (creates the publisher).
        crank: The :class:`~sim_bridge.crank.Crank` in the hand.
        client_id: The crank's physics client (``Plant.client_id``).
        qos: QoS profile of the bridge's outputs.
    """

    def __init__(self, node, crank, client_id, qos):
        self._crank = crank
        self._client_id = client_id
        self.publisher = node.create_publisher(
            WrenchStamped, wire.relative(wire.CRANK_GRIP_WRENCH), qos)
        self._message = WrenchStamped()
        self._message.header.frame_id = wire.GRIP_WRENCH_FRAME

    def publish(self, sec, nanosec):
        """Publish the force of the last physics step, stamped ``sec``, ``nanosec`` (t_k)."""
        message = self._message
        message.header.stamp.sec, message.header.stamp.nanosec = sec, nanosec
        force = message.wrench.force
        force.x, force.y, force.z = handle_force_n(self._crank, self._client_id).tolist()
        self.publisher.publish(message)
