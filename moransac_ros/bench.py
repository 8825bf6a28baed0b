"""
Run :mod:`moransac_ros.tools.bench`.

``python -m moransac_ros.bench``, the command's first name: runs
:mod:`moransac_ros.tools.bench`.
"""

import runpy

__all__: list[str] = []

if __name__ == '__main__':
    runpy.run_module('moransac_ros.tools.bench', run_name='__main__', alter_sys=True)
