import math

import pytest

import agents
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
    cfg, cases = _cases()
    alone = evaluate("sa-cadrl-right", cases, cfg, processes=1, seed=3)
    shared = evaluate("sa-cadrl-right", cases, cfg, processes=2, seed=3)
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
    ],
)
def test_bad_evaluations_are_refused_by_name(kwargs, match):
    cfg, cases = _cases()
    args = {"policy": "orca", "cases": cases, "config": cfg, **kwargs}
    with pytest.raises(ValueError, match=match):
        evaluate(**args)


def test_worker_processes_need_a_policy_name():
    cfg, cases = _cases()
    with pytest.raises(ValueError, match="policy name"):
        evaluate(agents.load_policy("orca", cfg), cases, cfg, processes=2)
