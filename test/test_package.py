"""The package __init__: the ROS-free core imports without rclpy and re-exports its names."""

import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CORE_MODULES = ['takegaki_control', 'takegaki_control.analysis', 'takegaki_control.bag',
                'takegaki_control.runners.scenario', 'takegaki_control.runners.inprocess_runner',
                'takegaki_control.certificates.gain_certificates', 'sim_bridge',
                'takegaki_control.sweeps', 'takegaki_control.sweeps.analyses',
                'takegaki_control.sweeps.roa_analysis', 'takegaki_control.sweeps.dask_executor']


def test_core_imports_without_rclpy():
    """Importing the core, analysis, bag I/O, runner, sweeps and sim_bridge never loads rclpy."""
    code = ('import sys\n' + ''.join(f'import {name}\n' for name in CORE_MODULES)
            + "print('rclpy' in sys.modules)\n")
    environment = dict(os.environ, PYTHONPATH=ROOT)
    output = subprocess.run([sys.executable, '-c', code], env=environment, cwd=ROOT,
                            capture_output=True, text=True, check=True, timeout=120)
    assert output.stdout.strip().splitlines()[-1] == 'False'


def test_public_names_are_exported():
    """Every name in __all__ exists on the package."""
    import takegaki_control
    missing = [name for name in takegaki_control.__all__ if not hasattr(takegaki_control, name)]
    assert not missing
    assert {'RobotModel', 'TaskSpace', 'Servo', 'ServoConfig'} <= set(takegaki_control.__all__)
