"""Tests of takegaki_control.node_runtime's parameter services, over DDS on its own domain."""

import time

from conftest import domain_range
from rcl_interfaces.msg import Parameter as ParameterMessage
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions
from takegaki_control.node_runtime import GuardedParameterService

DOMAIN_ID = domain_range(__file__)[0]
WAIT_S = 20.0


def test_a_malformed_parameter_is_rejected_and_the_node_keeps_serving():
    """A value of unknown type gets successful: false with a reason; the rest still apply."""
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID,
               signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node('guarded', context=context, start_parameter_services=False)
        GuardedParameterService(node)
        node.declare_parameter('gain', 1.0)
        caller = rclpy.create_node('caller', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.add_node(caller)

        def call(service_type, name, parameters):
            client = caller.create_client(service_type, f'/guarded/{name}')
            assert client.wait_for_service(timeout_sec=WAIT_S)
            future = client.call_async(service_type.Request(parameters=parameters))
            deadline = time.monotonic() + WAIT_S
            while not future.done() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.05)
            assert future.done(), 'no response'
            return future.result()

        malformed = ParameterMessage(name='gain', value=ParameterValue(type=77))
        valid = ParameterMessage(name='gain', value=ParameterValue(type=3, double_value=2.5))
        results = call(SetParameters, 'set_parameters', [malformed, valid]).results
        assert [r.successful for r in results] == [False, True]
        assert 'gain' in results[0].reason and '77' in results[0].reason
        assert node.get_parameter('gain').value == 2.5
        result = call(SetParametersAtomically, 'set_parameters_atomically',
                      [valid, malformed]).result
        assert not result.successful and '77' in result.reason
        valid.value.double_value = 4.0
        result = call(SetParametersAtomically, 'set_parameters_atomically', [valid]).result
        assert result.successful
        assert node.get_parameter('gain').value == 4.0
    finally:
        rclpy.shutdown(context=context)
