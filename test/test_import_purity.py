"""moransac_core is a pure library: importing all of it pulls in no ROS module."""

import subprocess
import sys

CHECK = """
import importlib, pkgutil, sys
import moransac_core
for info in pkgutil.walk_packages(moransac_core.__path__, 'moransac_core.'):
    importlib.import_module(info.name)
ros = sorted(m for m in sys.modules
             if m.split('.')[0] in ('rclpy', 'rosbag2_py', 'launch', 'launch_ros')
             or m.split('.')[0].endswith('_msgs') or m.split('.')[0].endswith('_srvs'))
print(len(list(pkgutil.walk_packages(moransac_core.__path__))), ros)
"""


def test_core_imports_no_ros_module() -> None:
    out = subprocess.run([sys.executable, '-c', CHECK], capture_output=True, text=True,
                         check=True).stdout.split()
    assert int(out[0]) >= 10, 'expected the whole core to be walked'
    assert out[1:] == ['[]'], f'ROS modules imported by moransac_core: {out[1:]}'
