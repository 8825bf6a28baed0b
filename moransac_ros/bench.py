"""
``python -m moransac_ros.bench``, the command's first name: runs
:mod:`moransac_ros.tools.bench`.
"""

import runpy

if __name__ == '__main__':
    runpy.run_module('moransac_ros.tools.bench', run_name='__main__', alter_sys=True)
