from pathlib import Path

import pytest

from bridge_harness import Processes

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SCENARIOS = [CONFIGS / f"scenario{i}.yaml" for i in range(1, 5)]


@pytest.fixture
def scenario1_path() -> Path:
    return CONFIGS / "scenario1.yaml"


@pytest.fixture
def procs(tmp_path):
    """The vehicle-sim and gcs-swarm processes a test starts, stopped by PID afterwards."""
    p = Processes(tmp_path)
    yield p
    p.stop_all()
