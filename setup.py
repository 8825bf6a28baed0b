"""
One distribution that installs moransac_core and moransac_ros in the layout ``ros2 run`` expects.

colcon (``setup.py develop/install`` with setup.cfg's ``install_scripts``) and pip (which ignores
setup.cfg's script dirs) both get the node executables under ``lib/moransac_ros/``: they are
shipped as data files, small launchers that run the node module with the prefix's Python.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'moransac_ros'
NODES = ('segmenter', 'grasp_planner', 'replay', 'calibrate_capture')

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
    # The shipped DPC weights and the demo's lab frames (PNG pairs, camera_params.json, their
    # MIT LICENSE), so that `moransac demo` works from any directory and a pip install.
    package_data={'moransac_core': ['weights/*.pt', 'data/lab_tabletop/*']},
    zip_safe=False,
    python_requires='>=3.10',
    # A real UR5 (moransac_core.robot.UrRtdeRobot); imported only when one is connected.
    extras_require={'robot': ['ur_rtde>=1.5,<2']},
    maintainer='moransac developers',
    maintainer_email='moransac@example.com',
    description='Multi-Object RANSAC plane clustering and suction grasping (ROS 2 Jazzy)',
    license='Apache-2.0',
    entry_points={'console_scripts': ['moransac = moransac_core.cli:main']},
)
