import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))

from gearcan.config.vehicle import DEFAULT_VEHICLE, load_vehicle


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle(DEFAULT_VEHICLE)
