import faulthandler
import os
import runpy
from pathlib import Path

import matplotlib
import pytest

matplotlib.use("Agg")

ROOT = Path(__file__).resolve().parents[1]

#: Seconds after which a test is taken to be stuck, not slow: the slowest take about a
#: minute on 2 cores. A loop that lost its stop (a rollout past its time limit, say)
#: would otherwise hold CI until its own limit, with no word of where it was.
TEST_TIME_LIMIT = float(os.environ.get("CROWDNAV_TEST_TIME_LIMIT", "900"))


_REAL_STDERR: list[int] = []


def pytest_configure(config):
    # While a test runs, pytest captures fd 2 into a file that an exit from the watchdog
    # never shows; the terminal's stderr is still fd 2 here, before capturing resumes.
    _REAL_STDERR.append(os.dup(2))


@pytest.fixture(autouse=True)
def _stuck_test_fails():
    """Ends the run with every thread's traceback once a test passes TEST_TIME_LIMIT."""
    faulthandler.dump_traceback_later(TEST_TIME_LIMIT, exit=True, file=_REAL_STDERR[0])
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="session", autouse=True)
def _sb3_logs_in_pytest_tmp(tmp_path_factory):
    """Other SB3 algorithms (PPO in the SB3 tests) make a folder in the temp dir per
    learn unless SB3_LOGDIR names one: the suite's go to its own temporary folder."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SB3_LOGDIR", str(tmp_path_factory.mktemp("sb3-logs")))
        yield


@pytest.fixture
def run_script(capsys, monkeypatch):
    """Runs one of the project's scripts in-process, as ``python SCRIPT ARGS`` would
    from the current folder, until it exits; returns its exit code and stderr."""

    def run(script: str, *args: str) -> tuple[object, str]:
        monkeypatch.setattr("sys.argv", [script, *args])
        with pytest.raises(SystemExit) as exit_info:
            runpy.run_path(str(ROOT / script), run_name="__main__")
        return exit_info.value.code, capsys.readouterr().err

    return run


@pytest.fixture(params=["numpy", "compiled"])
def r_norm_path(request, monkeypatch):
    """Runs a test with R_norm computed by numpy and by the compiled kernel
    (``agents/_norm_kernel.c``); the compiled run is skipped where it is not built."""
    from agents import lookahead

    if request.param == "numpy":
        monkeypatch.setattr(lookahead, "_norm_kernel", None)
    elif lookahead._norm_kernel is None:
        pytest.skip("the compiled R_norm (agents._norm_kernel) is not built here")
    return request.param
