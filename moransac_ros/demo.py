"""
Run :mod:`moransac_ros.tools.demo`.

``python -m moransac_ros.demo``, the command's first name: runs
:mod:`moransac_ros.tools.demo`.
"""

import runpy

__all__: list[str] = []

if __name__ == '__main__':
    runpy.run_module('moransac_ros.tools.demo', run_name='__main__', alter_sys=True)
