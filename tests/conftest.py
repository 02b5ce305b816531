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


def _missing(module):
    from importlib import import_module
    return import_module(module).missing()


# a test of a feature in an extra (pyproject.toml) runs where the extra is installed (.ci/run installs them all)
needs_bus = pytest.mark.skipif(_missing("gcs.live.swarmbus") is not None, reason=str(_missing("gcs.live.swarmbus")))
needs_html = pytest.mark.skipif(_missing("gcs.study.replay_html") is not None,
                                reason=str(_missing("gcs.study.replay_html")))
