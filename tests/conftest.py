from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ROOT / "configs"
SCENARIOS = [CONFIGS / f"scenario{i}.yaml" for i in range(1, 5)]


@pytest.fixture
def scenario1_path() -> Path:
    return CONFIGS / "scenario1.yaml"
