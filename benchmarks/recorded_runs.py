"""Run pytest files repeatedly and collect what each test recorded (``bridge_harness.record_run``), with
failures per test; optionally beside busy-looping processes, as on a loaded CI machine."""
import json
import os
import subprocess
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_tests(tests, runs: int, load: int = 0):
    """→ ({test name: [recorded rows]}, {test name: failures}) over ``runs`` runs of the pytest files."""
    record = Path(tempfile.mkdtemp()) / "runs.jsonl"
    env = {**os.environ, "RUN_RECORD": str(record), "PYTHONPATH": str(ROOT)}
    failed = defaultdict(int)
    hogs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(load)]
    try:
        for k in range(runs):                   # RUN_INDEX: a test that takes a seed may move to further ones
            out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-rfx", "-p", "no:cacheprovider", *tests],
                                 cwd=ROOT, env={**env, "RUN_INDEX": str(k)}, capture_output=True, text=True).stdout
            for line in out.splitlines():
                if line.startswith(("FAILED ", "XFAIL ")):
                    failed[line.split()[1].split("::")[-1]] += 1
    finally:
        for h in hogs:
            h.kill()
            h.wait()
    rows = defaultdict(list)
    for line in record.read_text().splitlines() if record.exists() else []:
        r = json.loads(line)
        rows[r["test"].split("::")[-1]].append(r)
    return rows, failed
