"""
The ROS tools beside the nodes.

The demo, the DDS benchmarks, the soak, the Trigger client, the parameter page, and the
harness they (and the tests) drive nodes with. Each keeps its first command, ``python -m
moransac_ros.<tool>`` (a stub of that name calls :func:`run_tool`); nothing in the nodes
imports them.

* :mod:`~moransac_ros.tools.demo`: the lab frames as a bag, replayed through the nodes.
* :mod:`~moransac_ros.tools.bench`: latency and drops of the segmenter over DDS.
* :mod:`~moransac_ros.tools.bench_stages`: the segmenter callback's stages, in process.
* :mod:`~moransac_ros.tools.soak`: a long replay at camera rate, memory and latency by window.
* :mod:`~moransac_ros.tools.trigger`: call a ``std_srvs/Trigger`` service (no ros2cli needed).
* :mod:`~moransac_ros.tools.harness`: node processes, a probe node, progress lines.
* :mod:`~moransac_ros.tools.param_docs`: docs/PARAMETERS.md from the nodes' parameter specs.
"""

import runpy

__all__ = ['run_tool']


def run_tool(name: str) -> None:
    """Run the tool ``moransac_ros.tools.<name>`` as ``python -m`` would (its stub's command)."""
    runpy.run_module(f'moransac_ros.tools.{name}', run_name='__main__', alter_sys=True)
