"""
One distribution that installs moransac_core and moransac_ros in the layout ``ros2 run`` expects.

colcon (``setup.py develop/install`` with setup.cfg's ``install_scripts``) and pip (which ignores
setup.cfg's script dirs) both get the node executables under ``lib/moransac_ros/``: they are
shipped as data files, small launchers that run the node module with the prefix's Python.
"""

import os
import shlex
import sys
from glob import glob

from setuptools import find_packages, setup
from setuptools.command.install import install

PACKAGE = 'moransac_ros'
NODES = ('segmenter', 'grasp_planner', 'replay', 'calibrate_capture')


class InstallWithInterpreter(install):
    """
    ``install`` that writes the interpreter running it into each installed node launcher
    (``installed=python3`` becomes its absolute path), so that under colcon a ``python3``
    first on PATH at run time (an activated environment) does not change the interpreter.
    The file is rewritten, not edited in place: a symlink install keeps the source intact.
    """

    def run(self) -> None:
        super().run()
        for path in self.get_outputs():
            if os.path.basename(path) in NODES and os.path.dirname(path).endswith(
                    os.path.join('lib', PACKAGE)):
                with open(path, encoding='utf-8') as source:
                    text = source.read()
                fixed = text.replace('installed=python3\n',
                                     f'installed={shlex.quote(sys.executable)}\n', 1)
                if fixed != text:
                    os.unlink(path)
                    with open(path, 'w', encoding='utf-8') as target:
                        target.write(fixed)
                    os.chmod(path, 0o755)

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(include=['moransac_core', 'moransac_core.*',
                                    'moransac_ros', 'moransac_ros.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', [f'resource/{PACKAGE}']),
        (f'share/{PACKAGE}', ['package.xml']),
        (f'share/{PACKAGE}/config', glob('config/*.yaml')),
        (f'share/{PACKAGE}/launch', glob('launch/*.py') + glob('launch/*.rviz')),
        (f'lib/{PACKAGE}', [f'moransac_ros/launchers/{node}' for node in NODES]),
    ],
    # The shipped DPC weights and pair classifier and the demo's lab frames (PNG pairs,
    # camera_params.json, their MIT LICENSE), so that `moransac demo` works from any
    # directory and a pip install.
    package_data={'moransac_core': ['weights/*.pt', 'weights/*.npz', 'data/lab_tabletop/*']},
    zip_safe=False,
    python_requires='>=3.10',
    # A real UR5 (moransac_core.robot.UrRtdeRobot); imported only when one is connected.
    extras_require={'robot': ['ur_rtde>=1.5,<2']},
    maintainer='moransac developers',
    maintainer_email='moransac@example.com',
    description='Multi-Object RANSAC plane clustering and suction grasping (ROS 2 Jazzy)',
    license='Apache-2.0',
    entry_points={'console_scripts': ['moransac = moransac_core.cli:main']},
    cmdclass={'install': InstallWithInterpreter},
)
