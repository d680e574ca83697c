"""The suite's own guard (``tests/conftest.py``): a stuck test ends the run with its
traceback instead of holding CI until CI's own time limit."""

import os
import subprocess
import sys
import time

from tests.conftest import ROOT

STUCK_TEST = """
import time

def test_stuck_in_a_loop():
    while True:
        time.sleep(0.05)
"""


def test_a_stuck_test_ends_the_run_with_where_it_was(tmp_path):
    (tmp_path / "test_stuck.py").write_text(STUCK_TEST)
    env = {**os.environ, "CROWDNAV_TEST_TIME_LIMIT": "2", "PYTHONPATH": str(ROOT)}
    start = time.monotonic()
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "tests.conftest",
            "-p",
            "no:cacheprovider",
            str(tmp_path / "test_stuck.py"),
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert time.monotonic() - start < 30
    assert done.returncode != 0
    assert "Timeout" in done.stderr
    assert "test_stuck_in_a_loop" in done.stderr
