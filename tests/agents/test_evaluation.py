import math
import os
import re
import subprocess
import sys
import textwrap
import warnings

import numpy as np
import pytest
import torch

import agents
from agents import evaluation
from agents.evaluation import evaluate
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig


def _cases():
    cfg = CrowdNavConfig(num_agents=2, num_slots=3)
    return cfg, scenarios.test_set(2, 2, seed=5, config=cfg, interacting=True)


def _same(a, b):
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


@pytest.mark.slow
def test_worker_processes_give_the_same_figures_bit_for_bit():
    threads = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        torch.ones(256, 256) @ torch.ones(256, 256)  # starts torch's thread pool
    finally:
        torch.set_num_threads(threads)
    cfg, cases = _cases()
    alone = evaluate("sa-cadrl-right", cases, cfg, processes=1, seed=3)
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        shared = evaluate("sa-cadrl-right", cases, cfg, processes=2, seed=3)
    # Python 3.12+ warns when it forks a multi-threaded process, as this one now is: the
    # workers must not be forked from it (see evaluation._pool_context).
    assert [str(w.message) for w in seen if "fork()" in str(w.message)] == []
    assert _same(alone, shared)
    assert alone["summary"]["cases"] == 4
    assert all(c["extra_time"] >= 0.0 for c in alone["cases"] if c["success"])


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"cases": []}, "no cases"),
        ({"processes": 0}, "processes 0"),
        ({"processes": 1.5}, "processes 1.5"),
        ({"processes": True}, "processes True"),
        ({"seed": None}, "seed None"),
        ({"seed": -1}, "seed -1"),
    ],
)
def test_bad_evaluations_are_refused_by_name(kwargs, match):
    cfg, cases = _cases()
    args = {"policy": "orca", "cases": cases, "config": cfg, **kwargs}
    with pytest.raises(ValueError, match=match):
        evaluate(**args)


def test_numpy_integers_count_as_integers():
    import numpy as np

    cfg, cases = _cases()
    res = evaluate("orca", cases[:1], cfg, processes=np.int64(1))
    assert res["summary"]["cases"] == 1
    assert len(scenarios.test_set(np.int64(2), 2, seed=0, config=cfg)) == 4


def test_worker_processes_need_a_policy_name():
    cfg, cases = _cases()
    with pytest.raises(ValueError, match="policy name"):
        evaluate(agents.load_policy("orca", cfg), cases, cfg, processes=2)


def test_policy_options_reach_the_policy_and_bad_ones_are_refused():
    cfg, cases = _cases()
    cases = cases[:1]
    free = evaluate(
        "sa-cadrl-right", cases, cfg, policy_options={"lookahead_reward": {"norm_penalty": 0.0}}
    )
    same = evaluate(
        "sa-cadrl-right",
        cases,
        cfg,
        policy_options={"lookahead_reward": {"norm_penalty": 0.0}, "norm_window": 10.0},
    )
    assert free["cases"] == same["cases"]  # no R_norm charged, over any window
    with pytest.raises(ValueError, match="policy_options horizon; allowed: lookahead_reward"):
        evaluate("sa-cadrl-right", cases, cfg, policy_options={"horizon": 1.0})
    with pytest.raises(ValueError, match="by name"):
        evaluate(agents.load_policy("orca", cfg), cases, cfg, policy_options={"norm_window": 1})
    # Refused in the caller's process before any worker starts, by the option's name.
    with pytest.raises(ValueError, match="norm_window"):
        evaluate("sa-cadrl-right", cases, cfg, processes=2, policy_options={"norm_window": -1})


def test_evaluate_takes_a_generator_of_cases_and_one_agent_cases_have_no_separation():
    from crowdnav_gym import Case

    lone = Case([[0.0, 0.0]], [[3.0, 0.0]], [0.3], [1.0])
    res = evaluate("orca", (c for c in [lone, lone]), CrowdNavConfig(num_agents=1))
    s = res["summary"]
    assert s["cases"] == 2 and s["success_rate"] == 100.0
    # No pair to separate: both figures are missing alike (was p10 NaN, average inf).
    assert np.isnan(s["min_sep_p10"]) and np.isnan(s["min_sep_avg"])
    with pytest.raises(TypeError, match="evaluate: cases is int; allowed: test cases"):
        evaluate("orca", 3)


class StraightCrowd:
    """A crowd as the protocol allows it: velocities() alone, no name."""

    def velocities(self, world, agents):
        return world.preferred_velocities(agents)


def test_a_crowd_object_without_a_name_is_evaluated_under_its_class_name():
    cfg, cases = _cases()
    res = evaluate(StraightCrowd(), cases[:1], cfg)
    assert res["policy"] == "StraightCrowd" and res["summary"]["cases"] == 1


def _uncallable_reset():
    crowd = StraightCrowd()
    crowd.reset = 1
    return crowd


@pytest.mark.parametrize(
    ("policy", "got"),
    [
        (lambda obs: 0, "function; allowed: .*subclass agents.Policy with it as act_batch"),
        (StraightCrowd, r"the class StraightCrowd, not an instance \(pass StraightCrowd\(\)\)"),
        (object(), "object; allowed"),
        (None, "NoneType; allowed"),
        (_uncallable_reset(), "StraightCrowd whose reset is not callable"),
    ],
)
def test_what_evaluate_cannot_run_is_refused_before_any_case(policy, got):
    cfg, cases = _cases()
    read = []

    def one_by_one():  # records how far evaluate read its cases
        for c in cases:
            read.append(c)
            yield c

    with pytest.raises(TypeError, match=f"^evaluate: policy is {got}") as err:
        evaluate(policy, one_by_one(), cfg)
    allowed = r"allowed: a policy name for agents.load_policy \('orca', .*an agents.Policy"
    assert re.search(allowed, str(err.value)) and "velocities(world, agents)" in str(err.value)
    assert read == []


def test_weights_with_a_policy_object_are_refused_not_ignored():
    policy = agents.load_policy("sa-cadrl-none")
    cases = scenarios.test_set(1, 2, 0)
    with pytest.raises(ValueError, match="weights='w.pt' with a policy object"):
        evaluate(policy, cases, weights="w.pt")


def test_results_are_written_as_strict_json(tmp_path):
    import json

    from agents.json_records import write_json

    # A share of no trajectories is NaN in the summary: null in the file, never NaN.
    summary = {"norm": {"overtaking": [float("nan"), float("nan")]}, "inf": -np.inf}
    summary["arrays"] = np.array([0.5, np.nan], dtype=np.float32)
    write_json(summary, tmp_path / "r.json")
    text = (tmp_path / "r.json").read_text()
    refuse = lambda token: pytest.fail(f"{token} in JSON")  # noqa: E731
    assert json.loads(text, parse_constant=refuse) == {
        "norm": {"overtaking": [None, None]},
        "inf": None,
        "arrays": [0.5, None],
    }


def test_workers_are_not_forked_from_the_caller():
    # Fork would copy locks that torch's or BLAS's threads may hold (see _pool_context).
    assert evaluation._pool_context().get_start_method() in {"forkserver", "spawn"}


_SCRIPT = """
from agents.evaluation import evaluate
from crowdnav_gym import scenarios

cases = scenarios.test_set(1, 2, seed=5)
{call}
"""


def _run_script(tmp_path, call: str) -> subprocess.CompletedProcess:
    script = tmp_path / "evaluate_script.py"
    script.write_text(textwrap.dedent(_SCRIPT.format(call=call)))
    return subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300
    )


@pytest.mark.slow
def test_a_script_calling_workers_at_its_top_level_is_told_to_guard_the_call(tmp_path):
    # Each worker (or the forkserver) imports the script, which would start a pool again.
    run = _run_script(tmp_path, 'print(evaluate("orca", cases, processes=2)["policy"])')
    assert run.returncode == 1 and run.stdout == ""
    last = run.stderr.strip().splitlines()[-1]
    assert last.startswith("RuntimeError: evaluate: a worker process ended abruptly")
    assert 'under `if __name__ == "__main__":` (or use processes=1)' in last


@pytest.mark.slow
def test_a_script_read_from_stdin_is_told_why_workers_cannot_start():
    # The workers would look for a file named "<stdin>" and stop with FileNotFoundError.
    script = textwrap.dedent(_SCRIPT.format(call='evaluate("orca", cases, processes=2)'))
    run = subprocess.run(
        [sys.executable, "-"], input=script, capture_output=True, text=True, timeout=300
    )
    assert run.returncode == 1
    assert run.stderr.strip().splitlines()[-1] == (
        "RuntimeError: evaluate: processes > 1 from a main script read from '<stdin>', not "
        "a file: worker processes import the main script from its file; allowed: a script "
        "saved to a file, python -c, a notebook, or processes=1"
    )
    assert "FileNotFoundError" not in run.stderr


@pytest.mark.slow
def test_a_guarded_script_runs_its_workers(tmp_path):
    call = """
if __name__ == "__main__":
    res = evaluate("orca", cases, processes=2)
    print(res["policy"], res["summary"]["cases"])
"""
    run = _run_script(tmp_path, call)
    assert run.returncode == 0, run.stderr
    assert run.stdout == "orca 2\n"


_PROBE = """
import os

import numpy as np
from concurrent.futures import ProcessPoolExecutor

from agents import evaluation


def probe(_):
    a = np.ones((300, 300))
    a @ a  # a product BLAS would share among its threads
    return os.environ.get("OPENBLAS_NUM_THREADS"), len(os.listdir("/proc/self/task"))


if __name__ == "__main__":
    ctx = evaluation._pool_context()
    with evaluation._one_thread_per_worker(ctx), ProcessPoolExecutor(2, mp_context=ctx) as pool:
        print(sorted(set(pool.map(probe, range(4)))))
    print(os.environ.get("OPENBLAS_NUM_THREADS"))
"""


@pytest.mark.slow
@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="counts threads in /proc")
def test_each_worker_computes_with_one_thread(tmp_path):
    # Workers as wide as the machine each would share its cores N ways (Table 1: 10 min
    # against 4 on 2 cores); this process's own settings are left as they were.
    script = tmp_path / "probe.py"
    script.write_text(_PROBE)
    env = {k: v for k, v in os.environ.items() if k not in evaluation._ONE_THREAD}
    run = subprocess.run(
        [sys.executable, str(script)], capture_output=True, text=True, timeout=300, env=env
    )
    assert run.returncode == 0, run.stderr
    assert run.stdout.splitlines() == ["[('1', 1)]", "None"]
