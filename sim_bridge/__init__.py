"""ROS-free PyBullet plant and emulation of the thesis's hardware.

The bridge node and the in-process runner are thin adapters over these
classes: :class:`Plant` (the true arm), :class:`EmulatedArm` (amplifiers,
transmission, friction, potentiometers and events around it) and
:class:`Crank` (the crank the hand turns).
"""

from sim_bridge.crank import Crank, crank_urdf, THESIS_RADIUS_M
from sim_bridge.devices.backlash import Backlash
from sim_bridge.devices.dc_amplifier import DcAmplifier
from sim_bridge.devices.device_config import (
    DeviceConfig, HARDWARE_SECTIONS, SECTIONS as DEVICE_SECTIONS)
from sim_bridge.devices.friction import Friction
from sim_bridge.devices.potentiometer import Potentiometer
from sim_bridge.devices.rotor_inertia import RotorInertia
from sim_bridge.emulated_arm import AppliedEffort, EmulatedArm, SensorReading
from sim_bridge.events import AttachedPayload, Disturbance, EventSchedule, Payload
from sim_bridge.plant import load_urdf_text, Plant, substep_plan
from sim_bridge.urdf_check import check_urdf

__all__ = [
    'AppliedEffort', 'AttachedPayload', 'Backlash', 'check_urdf', 'Crank', 'crank_urdf',
    'DcAmplifier', 'DEVICE_SECTIONS', 'DeviceConfig', 'Disturbance', 'EmulatedArm',
    'EventSchedule', 'Friction', 'HARDWARE_SECTIONS', 'load_urdf_text', 'Payload', 'Plant',
    'Potentiometer', 'RotorInertia', 'SensorReading', 'substep_plan', 'THESIS_RADIUS_M',
]
