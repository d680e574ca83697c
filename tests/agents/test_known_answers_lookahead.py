"""Known answers for the lookahead's R_norm sampling, arrival and contact tests, worked
out by hand (lookahead mutation audit): the reach of the penalty sets, the slots a crowd
query may drop, the last sample of a per-agent horizon, arrival within one step of a
fast agent, and which contacts :meth:`Lookahead.collisions` counts. Each is checked on
the compiled kernels and the numpy path they replace, and on the torch path where it
has one."""

import math

import numpy as np
import pytest
import torch

from agents.lookahead import Lookahead
from crowdnav_gym import CrowdNavEnv
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import BON, EGO_DIM, PHI
from crowdnav_gym.rewards import norm_charge
from crowdnav_gym.scenarios import Case
from tests.agents.test_known_answers_choice import STAND, _wrong_side_pass
from tests.agents.test_lookahead import STRAIGHT, _arrival_step, _ego_with
from tests.agents.test_step_kernel import numpy_only


def _norm_part(la, js, action):
    """R_norm of ``action`` in the torch step: its reward less the same step's without a
    norm."""
    plain = Lookahead(la.config.replace(norm="none"), horizon=la.horizon)
    x = torch.as_tensor(js)
    return float(la.step(x)[1][0, action] - plain.step(x)[1][0, action])


def _facing(neighbour, **kwargs):
    """A joint state (1, D) of :func:`_ego_with` whose real neighbour faces the agent
    (phi~ = pi): with the agent's heading 0, |phi~ - psi| = pi > 3 pi / 4."""
    js = _ego_with(neighbour, **kwargs)
    js[EGO_DIM + PHI] = math.pi
    return js[None]


def test_r_norm_reaches_the_far_corner_of_the_passing_set(monkeypatch):
    """A neighbour standing at (3.95, -1.95), facing the agent 6 m from its goal, is in
    the right-handed passing set (1 < p~x < 4, -2 < p~y < 0, eq. 7) while 4.41 m away:
    beyond hypot(4, 1.5) = 4.27 m, within hypot(4, 2) = 4.47 m, the farthest any set
    reaches. Over one 0.1 s step, standing or walking straight on at 0.5 m/s (0.05 m)
    keeps it there: one sample in the set, q_n = -0.25 per 0.5 s for 0.1 s, -0.05."""
    cfg = CrowdNavConfig(norm="right")
    la = Lookahead(cfg)
    js = _facing((3.95, -1.95, 0.0, 0.0))
    expected = norm_charge(cfg, 0.1)
    assert expected == pytest.approx(-0.05)
    for penalty in numpy_only(monkeypatch, lambda: la.norm_penalty(js)[0, [STRAIGHT, STAND]]):
        assert np.allclose(penalty, expected, rtol=1e-12, atol=0.0)
    for action in (STRAIGHT, STAND):
        assert _norm_part(la, js, action) == pytest.approx(expected, rel=1e-9)


def test_r_norm_counts_a_fast_neighbour_that_starts_beyond_reach_in_a_crowd_query(monkeypatch):
    """Four slots (more than the few for which no slot is dropped), one of them real: a
    neighbour 8 m ahead, 1.5 m to the right, facing and walking at the agent at 3 m/s,
    the agent standing with a 2 s horizon. At t its p~x is 8 - 3 t, in the passing set's
    (1, 4) for t in (4/3, 7/3): the samples 1.4, 1.5, ..., 2.0 s, seven of the twenty,
    each charged q_n for 0.1 s: -0.35. It starts 8.14 m away, beyond the sets' 4.47 m
    plus what the agent covers in 2 s (1 m), but within that plus what the neighbour
    covers (6 m): a slot dropped for the agent's speed alone would pay nothing."""
    cfg = CrowdNavConfig(num_agents=5, num_slots=4, norm="right")
    la = Lookahead(cfg, horizon=2.0)
    js = _facing((8.0, -1.5, -3.0, 0.0), num_slots=4)
    expected = 7 * norm_charge(cfg, 0.1)
    assert expected == pytest.approx(-0.35)
    for penalty in numpy_only(monkeypatch, lambda: la.norm_penalty(js)[0, STAND]):
        assert penalty == pytest.approx(expected, rel=1e-12)
    assert _norm_part(la, js, STAND) == pytest.approx(expected, rel=1e-9)


def test_a_per_agent_horizon_charges_the_norm_sample_at_its_own_end(monkeypatch):
    """The wrong-side pass (in the right-handed passing set from 0.3 s on, driving
    straight on) with a per-agent horizon: 0.3 m at 1 m/s is three 0.1 s intervals,
    0.3 s, sampled at 0.1, 0.2 and 0.3 s, the last of them in the set: 0.1 s of q_n,
    -0.05, as a fixed 0.3 s horizon charges it (and the env over those three steps)."""
    cfg, js, _ = _wrong_side_pass()
    la = Lookahead(cfg, horizon=4.0, horizon_distance=0.3)
    assert la.horizons(js[:, 1, None])[0, 0] == pytest.approx(0.3)
    expected = norm_charge(cfg, 0.1)
    fixed = Lookahead(cfg, horizon=0.3).norm_penalty(js)[0, STRAIGHT]
    assert fixed == pytest.approx(expected, rel=1e-9)

    def run():
        with_norm, without = la.step(js)[1], la.step(js, norm=False)[1]
        return la.norm_penalty(js)[0, STRAIGHT], with_norm[0, STRAIGHT] - without[0, STRAIGHT]

    for penalty, in_step in numpy_only(monkeypatch, run):
        assert penalty == pytest.approx(expected, rel=1e-9)
        assert in_step == pytest.approx(expected, rel=1e-9)
    assert _norm_part(la, js, STRAIGHT) == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize(("horizon", "reward"), [(None, 1.0), (2.0, 0.12)])
def test_a_fast_agent_arrives_within_a_step_shorter_than_its_own_reach(
    horizon, reward, monkeypatch
):
    """Alone, 0.22 m from its goal at v_pref 1.5 m/s: straight on at full speed covers
    0.15 m in the 0.1 s step and ends 0.07 m from the goal, within the 0.1 m tolerance
    (a step at 1 m/s would end 0.12 m away, outside it). Over one step arrival pays
    R_col's +1; over 2 s the goal's reward is discounted over the 0.12 m to the
    tolerance's edge, gamma^0.12. The batch is this one state alone, so that no other
    row keeps arrival in question."""
    cfg = CrowdNavConfig(num_agents=2, num_slots=1)
    la = Lookahead(cfg) if horizon is None else Lookahead(cfg, horizon=horizon)
    js = _ego_with(None, num_slots=1, dg=0.22, v_pref=1.5)[None]
    expected = reward if horizon is None else la.gamma**reward

    def run():
        _, r, _, terminal = la.step(js)
        return float(r[0, STRAIGHT]), bool(terminal[0, STRAIGHT])

    for r, terminal in numpy_only(monkeypatch, run):
        assert terminal and r == pytest.approx(expected, rel=1e-12)
    _, r, _, terminal = la.step(torch.as_tensor(js))
    assert bool(terminal[0, STRAIGHT]) and float(r[0, STRAIGHT]) == pytest.approx(expected)


def test_over_a_long_horizon_collisions_ends_the_contact_test_at_arrival():
    """1.5 m from the goal at 1 m/s, a neighbour standing on the run 0.3 m past it:
    straight on enters the goal tolerance after 1.4 s and would touch the neighbour
    (0.6 m centre to centre) at x = 1.7, after 1.7 s. :meth:`Lookahead.step` counts the
    arrival (terminal, with the goal's reward), so :meth:`Lookahead.collisions` must not
    count that contact, even asked for the whole 2 s; a neighbour standing before the
    goal, at x = 1.2, is met at x = 0.6, after 0.6 s, before arrival."""
    beyond_reward, beyond_terminal, cfg, la = _arrival_step([2.3, 0.0])
    assert beyond_terminal and beyond_reward == pytest.approx(la.gamma**1.4, rel=1e-9)
    for at, hit_within in (([2.3, 0.0], None), ([1.2, 0.0], 0.6)):
        case = Case([[0.0, 0.0], at], [[1.5, 0.0], [at[0], 9.0]], [0.3, 0.3], [1.0, 1.0])
        obs, _ = CrowdNavEnv(config=cfg, case=case).reset(seed=0)
        js = obs[None].astype(np.float64)
        hits = la.collisions(js, 2.0)[0, STRAIGHT]
        if hit_within is None:
            assert not hits
        else:
            assert hits and la.collisions(js, hit_within + 0.01)[0, STRAIGHT]
            assert not la.collisions(js, hit_within - 0.01)[0, STRAIGHT]


def test_collisions_count_real_neighbours_only_as_the_step_does():
    """A lone agent whose virtual agent stands 1 m straight behind it (virtual_distance
    1), with a fan of headings all round: backing away at 160 degrees at 1 m/s would
    touch it (0.6 m centre to centre) at t = cos 20 - sqrt(cos^2 20 - 0.64) = 0.447 s,
    within the imminent-contact time of 0.5 s. A virtual agent is nobody: neither the
    step nor :meth:`Lookahead.collisions` counts it; made real, it is hit within 0.45 s
    and not within 0.44 s."""
    span = math.pi * (1 - 1 / 9)
    cfg = CrowdNavConfig(num_agents=1, num_slots=1, virtual_distance=1.0, action_heading_span=span)
    obs, _ = CrowdNavEnv(config=cfg, case=Case([[0.0, 0.0]], [[6.0, 0.0]], [0.3], [1.0])).reset(
        seed=0
    )
    js = obs[None].astype(np.float64)
    la = Lookahead(cfg, horizon=2.0)
    back = [36, 44]  # full speed at -160 and +160 degrees
    assert np.allclose(la.actions_np[back], [[-0.9397, -0.3420], [-0.9397, 0.3420]], atol=1e-4)
    assert not la.collisions(js, 0.5).any() and not la.step(js)[3].any()
    real = js.copy()
    real[0, EGO_DIM + BON] = 1.0
    assert np.array_equal(np.flatnonzero(la.collisions(real, 0.5)[0]), back)
    assert la.collisions(real, 0.45)[0, back].all()
    assert not la.collisions(real, 0.44)[0, back].any()
    assert la.step(real)[3][0, back].all()


def test_without_a_norm_norm_penalty_is_zero_in_the_shape_it_promises():
    """R_norm is (B, A) for every candidate of every state whatever the norm, so that
    ``q + la.norm_penalty(js)`` adds it as it does under a norm; with ``rows`` it is one
    value per (state, action) pair."""
    js = np.stack([_ego_with(None)] * 2)
    for norm in ("none", "right"):
        la = Lookahead(CrowdNavConfig(norm=norm))
        penalty = la.norm_penalty(js)
        assert penalty.shape == (2, la.num_actions)
        assert not penalty.any()
        pairs = la.norm_penalty(js, rows=np.array([0, 1, 1]), acts=np.array([STRAIGHT, STAND, 3]))
        assert pairs.shape == (3,)
        assert not pairs.any()
