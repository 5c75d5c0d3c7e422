"""ament_python build of takegaki_control (also pip-installable into a venv)."""

from glob import glob
import os

from setuptools import find_packages, setup

PACKAGE = 'takegaki_control'
EXECUTABLES = {
    'takegaki': 'takegaki_control.cli:main',
    'servo': 'takegaki_control.ros.servo_node:main',
    'recorder': 'takegaki_control.ros.recorder_node:main',
    'bridge': 'sim_bridge.bridge_node:main',
}


def _config_files():
    pairs = []
    for directory in sorted({os.path.dirname(path) for path in glob('config/**/*', recursive=True)
                             if os.path.isfile(path)}):
        files = sorted(path for path in glob(os.path.join(directory, '*')) if os.path.isfile(path))
        pairs.append((os.path.join('share', PACKAGE, directory), files))
    return pairs


setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*', 'bench', 'bench.*']),
    package_data={'takegaki_control.bag': ['msg/*/*.msg', 'msg/*.msg', 'msg/NOTICE']},
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        (os.path.join('share', PACKAGE), ['package.xml']),
        (os.path.join('share', PACKAGE, 'launch'), sorted(glob('launch/*.launch.py'))),
        # What `ros2 run` executes; each picks the interpreter of its prefix.
        (os.path.join('lib', PACKAGE), [os.path.join('resource', 'lib', name)
                                        for name in EXECUTABLES]),
    ] + _config_files(),
    install_requires=['setuptools'],
    zip_safe=False,
    maintainer='takegaki_control developers',
    maintainer_email='dev@takegaki.invalid',
    description='Task-space feedback control with gravity compensation (Takegaki 1981)',
    license='Apache-2.0',
    # colcon runs pytest when the test extra names it (setuptools >= 72 drops tests_require).
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [f'{name} = {target}' for name, target in EXECUTABLES.items()],
    },
)
