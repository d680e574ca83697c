"""Random valid configurations keep the env's contracts: every accepted config resets
and steps, its observations stay in the space, its rewards are finite, its info keeps
its keys, and the same seed replays bit for bit. A config that no reset could use is
refused at construction, naming its field, not at some later reset."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import crowdnav_gym  # noqa: F401
from crowdnav_gym.config import SCENARIOS, TWO_AGENT_SCENARIOS, CrowdNavConfig


def _pair(lo: float, hi: float) -> st.SearchStrategy[tuple[float, float]]:
    value = st.floats(lo, hi, allow_nan=False)
    return st.tuples(value, value).map(lambda p: (min(p), max(p)))


@st.composite
def configs(draw: st.DrawFn) -> dict:
    scenario = draw(st.sampled_from(SCENARIOS))
    n = 2 if scenario in TWO_AGENT_SCENARIOS else draw(st.integers(1, 7))
    kw = {"scenario": scenario, "num_agents": n}
    if draw(st.booleans()):
        kw["min_agents"] = draw(st.integers(1, n))
    if draw(st.booleans()):
        kw["area_size"] = draw(st.floats(1.0, 2000.0))
    if draw(st.booleans()):
        kw["radius_range"] = draw(_pair(0.01, 1.5))
    if draw(st.booleans()):
        kw["v_pref_range"] = draw(_pair(0.01, 20.0))
    if draw(st.booleans()):
        kw["scenario_noise"] = draw(st.floats(0.0, 2.0))
    if draw(st.booleans()):
        kw["dt"] = draw(st.floats(1e-3, 1.0))
    if draw(st.booleans()):
        kw["penalty_interval"] = draw(st.sampled_from([1e-3, 0.05, 0.5, 100.0]))
    kw["num_slots"] = draw(st.integers(1, 5))
    kw["norm"] = draw(st.sampled_from(["none", "left", "right"]))
    kw["action_type"] = draw(st.sampled_from(["discrete", "continuous"]))
    kw["crowd"] = draw(st.sampled_from(["orca", "noncooperative", "static"]))
    kw["vehicle"] = draw(st.sampled_from(["holonomic", "diff_drive"]))
    if kw["vehicle"] == "diff_drive" and draw(st.booleans()):
        kw["max_linear_accel"] = draw(st.floats(1e-3, 100.0))
    return kw


def _episode(kw: dict, seed: int, steps: int) -> list:
    env = gym.make("CrowdNav-v0", **kw)
    env.action_space.seed(seed)
    obs, info = env.reset(seed=seed)
    keys = set(info)
    record = [obs]
    for _ in range(steps):
        assert env.observation_space.contains(obs), obs
        assert np.isfinite(obs).all()
        mask = info.get("action_mask")
        action = (
            env.action_space.sample(mask=mask.astype(np.int8))
            if (mask is not None and kw["action_type"] == "discrete")
            else env.action_space.sample()
        )
        obs, reward, terminated, truncated, info = env.step(action)
        assert isinstance(reward, float) and math.isfinite(reward)
        assert isinstance(terminated, bool) and isinstance(truncated, bool)
        assert set(info) == keys
        record += [obs, reward]
        if terminated or truncated:
            break
    return record


#: What a reset of an accepted config may fail on: too many agents for the area or the
#: circle, or a jitter that keeps putting two of a canonical case's starts in contact.
_DRAWS_THAT_MAY_FAIL = (
    "cannot place",
    "no interacting case",
    "do not fit on a circle",
    "put the starts of",
    "into contact in each of",
)


def test_every_scenario_with_the_defaults_is_accepted():
    # The property test takes any refusal at construction: it must not be every one.
    for scenario in SCENARIOS:
        n = 2 if scenario in TWO_AGENT_SCENARIOS else 4
        CrowdNavConfig(scenario=scenario, num_agents=n, vehicle="diff_drive", norm="right")


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(configs(), st.integers(0, 2**16))
def test_accepted_configs_reset_step_and_replay(kw, seed):
    try:
        CrowdNavConfig(**kw)
    except ValueError as err:
        # Refused up front, by field: allowed.
        assert str(err).startswith("config field '"), err
        event("refused at construction")
        return
    try:
        first = _episode(kw, seed, 15)
    except ValueError as err:
        # Only the draws of starts and goals may fail for a config, and then in the
        # scenario's own terms, never from inside numpy.
        assert any(reason in str(err) for reason in _DRAWS_THAT_MAY_FAIL), err
        event("no case drawn")
        return
    event("ran")
    again = _episode(kw, seed, 15)
    assert len(first) == len(again)
    for a, b in zip(first, again, strict=True):
        assert np.array_equal(a, b)
