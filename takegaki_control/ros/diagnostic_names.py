"""Names of the ``/diagnostics`` statuses: now part of :mod:`takegaki_control.ros.wire`.

Kept so ``sim_bridge.bridge_node`` imports them from here until it imports the wire module.
"""

from takegaki_control.ros.wire import (BRIDGE_TASK, PARAMETERS_TASK, SERVO_TASK,  # noqa: F401
                                       status_name)
