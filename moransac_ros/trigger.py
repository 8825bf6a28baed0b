"""
Run :mod:`moransac_ros.tools.trigger`.

``python -m moransac_ros.trigger``, the command's first name: runs
:mod:`moransac_ros.tools.trigger`.
"""

import runpy

__all__: list[str] = []

if __name__ == '__main__':
    runpy.run_module('moransac_ros.tools.trigger', run_name='__main__', alter_sys=True)
