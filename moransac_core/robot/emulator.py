"""
``python -m moransac_core.robot.emulator``: the UR emulator's command line.

This is the command line under the name the robot issues gave it. The emulator lives in
:mod:`moransac_core.testing.ur_emulator` (``python -m moransac_core.testing.ur_emulator`` is
the same command); importing this module does nothing, so the robot package never loads the
emulator.
"""

import runpy

__all__: list[str] = []

if __name__ == '__main__':
    runpy.run_module('moransac_core.testing.ur_emulator', run_name='__main__', alter_sys=True)
