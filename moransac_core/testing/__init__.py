"""
Tools for tests and for trying the project without hardware.

Nothing at run time imports them (``test/test_import_graph.py`` holds it).

* :mod:`~moransac_core.testing.ur_emulator`: a loopback UR controller that the real ur_rtde
  client drives (``python -m moransac_core.testing.ur_emulator``; docs/UR_EMULATOR.md).
"""

__all__: list[str] = []
