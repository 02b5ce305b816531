"""Without an extra (pyproject.toml), its feature says so in one line naming the extra, never a traceback:
the swarm bus (``agents``: gcs-swarm agent, watch, demo --agents) exits 2 before anything is opened or written;
replay.html (``html``) is left out of the run directory with a note, the rest written. The extra's module is
made unimportable for the process under test by a package of its name on its path that raises ImportError."""
import os
import subprocess
import sys

import pytest

from bridge_harness import ROOT

SHORT = ROOT / "configs" / "short.yaml"


def run_without(module, tmp_path, *argv):
    stub = tmp_path / "without" / module
    stub.mkdir(parents=True)
    (stub / "__init__.py").write_text(f"raise ImportError('{module} is not installed (a test stub)')\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join((str(stub.parent), str(ROOT), os.environ.get("PYTHONPATH", "")))}
    return subprocess.run([sys.executable, "-m", "gcs", *argv], capture_output=True, text=True, timeout=120,
                          env=env, cwd=tmp_path)


@pytest.mark.parametrize("argv", [
    ["agent", "--connect", "tcp:127.0.0.1:1", "--config", str(SHORT)],
    ["watch", "--config", str(SHORT)],
    ["demo", "--agents", "--log", "demo"],
])
def test_without_zenoh_the_swarm_bus_commands_exit_2_in_one_line_naming_the_extra(tmp_path, argv):
    p = run_without("zenoh", tmp_path, *argv)
    assert p.returncode == 2, p.stdout + p.stderr
    assert p.stdout == "" and p.stderr.count("\n") == 1, p.stderr
    assert "error: the swarm bus needs Eclipse Zenoh" in p.stderr and "pip install 'gcs-swarm[agents]'" in p.stderr
    assert not (tmp_path / "demo").exists()


def test_without_plotly_simulate_writes_the_rest_and_notes_the_missing_replay_html(tmp_path):
    p = run_without("plotly", tmp_path, "simulate", "--config", str(SHORT), "--vehicles", "3", "--out", "run")
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr and p.stderr.count("\n") == 1, p.stderr
    assert "replay.html not written" in p.stderr and "pip install 'gcs-swarm[html]'" in p.stderr
    assert p.stdout.strip().endswith("/: metrics.json, scenario.yaml, trajectories.png, trajectory.csv"), p.stdout
    assert not (tmp_path / "run" / "replay.html").exists()
