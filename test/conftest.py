"""Shared fixtures."""

import pytest
from helpers import analytic_frame

from moransac_core.io.frames import Frame


@pytest.fixture
def frame() -> Frame:
    return analytic_frame()
