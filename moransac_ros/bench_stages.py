"""
Run :mod:`moransac_ros.tools.bench_stages`.

``python -m moransac_ros.bench_stages``, the command's first name: runs
:mod:`moransac_ros.tools.bench_stages`.
"""

import runpy

__all__: list[str] = []

if __name__ == '__main__':
    runpy.run_module('moransac_ros.tools.bench_stages', run_name='__main__', alter_sys=True)
