"""
Run :mod:`moransac_ros.tools.soak`.

``python -m moransac_ros.soak``, the command's first name: runs
:mod:`moransac_ros.tools.soak`.
"""

import runpy

__all__: list[str] = []

if __name__ == '__main__':
    runpy.run_module('moransac_ros.tools.soak', run_name='__main__', alter_sys=True)
