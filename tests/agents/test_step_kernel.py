"""The compiled step, free runs and smoothness cost (agents/_step_kernel.c) against the
numpy path they replace."""

import shutil
import sysconfig

import numpy as np
import pytest
from kernel_scenes import dense_states, numpy_rounds_as_libm, positions

import agents
from agents import lookahead
from agents.lookahead import Lookahead
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import BON, DG, EGO_DIM, OTHER_DIM, OVX, OVY, PSI, VPREF, VX, VY

kernel = lookahead._step_kernel
needs_kernel = pytest.mark.skipif(kernel is None, reason="agents._step_kernel is not built")
#: Where numpy's transcendental functions are not libm's, the paths agree to rounding.
EXACT = numpy_rounds_as_libm()

HORIZONS = [
    {},  # one env step
    {"horizon": 2.0},
    {"horizon": 4.0, "horizon_distance": 2.0, "norm_window": 0.5},  # the shipped policies'
]


def numpy_only(monkeypatch, fn):
    """``fn()`` with the compiled kernels, then with neither (as without a compiler)."""
    compiled = fn()
    with monkeypatch.context() as m:
        m.setattr(lookahead, "_step_kernel", None)
        m.setattr(lookahead, "_norm_kernel", None)
        numpy = fn()
    return compiled, numpy


def same(a, b):
    if EXACT or a.dtype == bool:
        return np.array_equal(a, b, equal_nan=True)
    return np.allclose(a, b, rtol=1e-12, atol=1e-12, equal_nan=True)


def crowded_states(seed, n, k):
    """Dense scenes with arrivals, contacts, near misses and neighbours at rest."""
    rng = np.random.default_rng(seed)
    js = dense_states(rng, n, k)
    js[::5, DG] *= 0.05  # within reach of the goal
    nb = js[:, EGO_DIM:].reshape(n, k, OTHER_DIM)
    nb[::13, :, :2] *= 0.1  # touching
    nb[::4, 0, OVX : OVY + 1] = 0.0  # at rest: no relative motion while standing still
    return js


def test_the_install_builds_the_step_kernel_where_a_c_compiler_is_found():
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:
        pytest.skip(f"no C compiler ({compiler}); the numpy path runs instead")
    assert kernel is not None, "pip install -e . should have built agents._step_kernel"


@needs_kernel
@pytest.mark.parametrize("slots", [1, 3, 6])
@pytest.mark.parametrize("proximity", ["monotone", "literal"])
@pytest.mark.parametrize("horizons", HORIZONS)
@pytest.mark.parametrize("norm", ["none", "right"])
def test_the_kernel_computes_the_step_bit_for_bit_as_numpy(
    slots, proximity, horizons, norm, monkeypatch
):
    cfg = CrowdNavConfig(
        num_agents=slots + 1, num_slots=slots, norm=norm, proximity_penalty=proximity
    )
    la = Lookahead(cfg, **horizons)
    dense = crowded_states(slots, 300, slots)
    # What numpy decides for a whole batch: every slot real or some virtual, some agent
    # near its goal or none.
    all_real = dense.copy()
    all_real[:, EGO_DIM + BON :: OTHER_DIM] = 1.0
    far = dense.copy()
    far[:, DG] += 5.0
    for js in (dense, all_real, far):
        assert la.compiled_step_for(js)
        compiled, numpy = numpy_only(monkeypatch, lambda js=js: la.step(js))
        for a, b in zip(compiled, numpy, strict=True):
            assert same(a, b)
    nxt, reward, _, terminal = la.step(dense)
    # Contacts, arrivals and near misses all occur, so that the test can fail.
    assert (reward == cfg.reward_collision).any() or (reward < cfg.reward_collision / 2).any()
    assert (terminal & (reward > 0.5)).mean() > 0.01
    assert ((reward < 0) & (reward > cfg.reward_collision / 2)).mean() > 0.01


@needs_kernel
@pytest.mark.parametrize("norm", ["none", "left", "right"])
@pytest.mark.parametrize("slots", [1, 3])
def test_the_kernel_finds_the_same_free_runs_and_values_as_numpy(norm, slots, monkeypatch):
    cfg = CrowdNavConfig(num_agents=slots + 1, num_slots=slots, norm=norm)
    la = Lookahead(cfg, horizon=4.0, horizon_distance=2.0)
    nxt = la.step(crowded_states(20 + slots, 300, slots))[0]
    compiled, numpy = numpy_only(monkeypatch, lambda: la.free_run_values(nxt))
    assert same(compiled[0], numpy[0]) and same(compiled[1], numpy[1])
    assert 0.2 < compiled[0].mean() < 0.95  # free runs and others
    # With the R_norm kernel alone (an install whose step kernel failed to build), the
    # clearance is numpy's and the norm's sets along the run the kernel's.
    with monkeypatch.context() as m:
        m.setattr(lookahead, "_step_kernel", None)
        norm_kernel_only = la.free_run_values(nxt)
    assert same(norm_kernel_only[0], numpy[0]) and same(norm_kernel_only[1], numpy[1])
    # One row of states at once (the network's asks), and a batch where no run starts
    # clear.
    row = nxt[3]
    compiled, numpy = numpy_only(monkeypatch, lambda: la.free_run_values(row))
    assert same(compiled[0], numpy[0]) and same(compiled[1], numpy[1])
    blocked = nxt[:, :5].copy()
    blocked[..., EGO_DIM : EGO_DIM + 2] = 0.0  # a neighbour on top of every agent
    blocked[..., EGO_DIM + BON] = 1.0
    compiled, numpy = numpy_only(monkeypatch, lambda: la.free_run_values(blocked))
    assert not compiled[0].any() and same(compiled[0], numpy[0]) and same(compiled[1], numpy[1])


@needs_kernel
@pytest.mark.parametrize("costs", [None, (0.0, 0.3), (0.2, 0.0)])
def test_the_kernel_computes_the_smoothness_cost_bit_for_bit_as_numpy(costs, monkeypatch):
    policy = agents.load_policy("sa-cadrl-none")
    if costs is not None:
        policy.turn_cost, policy.speed_cost = costs
    js = crowded_states(3, 400, policy.config.num_slots)
    js[::3, VX : VY + 1] = 0.0  # at rest: no turning cost
    js[::7, PSI] = 3.0
    compiled, numpy = numpy_only(monkeypatch, lambda: policy.smoothness_cost(js))
    assert same(compiled, numpy)
    assert (compiled > 0).mean() > 0.5 and (compiled == 0).any()


@needs_kernel
@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-none", "sa-cadrl-right"])
def test_the_kernels_score_and_choose_as_numpy(name, monkeypatch):
    policy = agents.load_policy(name)
    k = policy.config.num_slots
    js = crowded_states(9, 240, k)
    # Agents and neighbours at rest (standing is rescored there), and copies of a state
    # mirrored across the goal line (tied free runs).
    js[:40, VX : VY + 1] = 0.0
    js[:40, EGO_DIM + OVX :: OTHER_DIM] = js[:40, EGO_DIM + OVY :: OTHER_DIM] = 0.0
    js[200:, EGO_DIM:] = 0.0
    js[200:, EGO_DIM + 5 :: OTHER_DIM] = 20.0  # every neighbour far, virtual
    js[200:, PSI] = 0.0
    js[200:, VX : VY + 1] = (1.0, 0.0)
    seen = []
    scan = kernel.scan
    monkeypatch.setattr(kernel, "scan", lambda *a: seen.append(scan(*a)) or seen[-1])

    def run():
        rows = [policy.greedy(js[i : i + 20]) for i in range(0, len(js), 20)]
        return policy.action_values(js), np.concatenate(rows)

    (q, best), (q_np, best_np) = numpy_only(monkeypatch, run)
    assert same(q, q_np) and np.array_equal(best, best_np)
    # The compiled scan saw batches with standing in question, with tied bests, and
    # with neither (where its argmax is the choice).
    assert any(may for may, _ in seen) and any(tie for _, tie in seen)
    assert (False, False) in seen


@needs_kernel
@pytest.mark.slow
@pytest.mark.skipif(not EXACT, reason="numpy's sin, cos, arctan2 or power is not libm's here")
@pytest.mark.parametrize("name", ["cadrl", "sa-cadrl-none", "sa-cadrl-right"])
def test_the_kernels_leave_the_shipped_policies_trajectories_as_they_are(name, monkeypatch):
    cfg = CrowdNavConfig(num_agents=4)
    policy = agents.load_policy(name, cfg)
    cases = scenarios.test_set(2, 4, 8, cfg, True, 0.3)

    compiled, numpy = numpy_only(monkeypatch, lambda: positions(policy, cases, cfg))
    for a, b in zip(compiled, numpy, strict=True):
        assert np.array_equal(a, b)


@needs_kernel
def test_the_kernel_refuses_buffers_of_the_wrong_size():
    b, na, k, d = 2, 3, 1, EGO_DIM + OTHER_DIM
    la = Lookahead(CrowdNavConfig(num_agents=2, num_slots=1))
    js = np.zeros((b, d))
    js[:, 1] = 1.0
    terms = la._action_terms(la.actions_np[:na])
    out = [np.zeros(b * na * d), np.zeros(b * na), np.zeros(b * na), np.zeros(b * na, bool)]
    rest = [(b, na, k, d, EGO_DIM, OTHER_DIM), lookahead._STEP_EGO_FIELDS]
    rest += [lookahead._STEP_NB_FIELDS, (False, True, True), (1.0,) * 16]
    args = [js, terms.ax, terms.ay, terms.heading, terms.moving, *out, *rest]
    assert kernel.step(*args) is None
    short = list(args)
    short[6] = np.zeros(b * na - 1)
    with pytest.raises(ValueError, match="reward holds 40 bytes; expected 6 float64"):
        kernel.step(*short)
    flags = list(args)
    flags[8] = np.zeros(b * na)
    with pytest.raises(ValueError, match="terminal holds 48 bytes; expected 6 bool"):
        kernel.step(*flags)
    wrong = list(args)
    wrong[9] = (b, na, k, d + 1, EGO_DIM, OTHER_DIM)
    with pytest.raises(ValueError, match="_step_kernel: inconsistent shape"):
        kernel.step(*wrong)
    with pytest.raises(TypeError):
        kernel.step(*args[:-1])
    best = np.empty(b, dtype=np.int64)
    with pytest.raises(ValueError, match="stand is not an action"):
        kernel.scan(np.zeros((b, na)), na, best, (b, na))
    with pytest.raises(ValueError, match="index out of range"):
        q = np.empty(b * na)
        kernel.scores(*(np.zeros(b * na),) * 2, np.zeros(b * na, bool), np.zeros(b * na),
                      np.array([b * na]), np.zeros(1), q, 1)  # fmt: skip
    with pytest.raises(ValueError, match="dist holds"):
        kernel.free_runs(
            js, np.zeros(b, bool), np.zeros(b), np.zeros(b * k + 1), (b, k, d, EGO_DIM, OTHER_DIM),
            lookahead._CLEAR_FIELDS, (0.1, 0.5, 0.9),
        )  # fmt: skip


@needs_kernel
def test_float32_joint_states_take_the_numpy_step(monkeypatch):
    la = Lookahead(CrowdNavConfig(num_agents=4, num_slots=3), horizon=2.0)
    js = crowded_states(5, 100, 3).astype(np.float32)
    called = []
    monkeypatch.setattr(la, "_compiled_step", lambda *a: called.append(a))
    step = la.step(js)
    assert not called and not la.compiled_step_for(js)
    monkeypatch.setattr(lookahead, "_step_kernel", None)
    for a, b in zip(step, la.step(js), strict=True):
        assert same(a, b)


#: Times 8 (a float64's bytes) this is 8 more than a multiple of 2**64, so that a size it
#: enters wraps to a small one: one row's, say, or one action's.
WRAPS = 2**61 + 1
D = EGO_DIM + OTHER_DIM


def _step_call(shape=None, ego_fields=None, nb_fields=None, b=2, na=3):
    """kernel.step's arguments for b states and na actions, with ``shape`` (else the
    consistent one) and the fields given."""
    la = Lookahead(CrowdNavConfig(num_agents=2, num_slots=1))
    terms = la._action_terms(la.actions_np[:na])
    out = [np.zeros(b * na * D), np.zeros(b * na), np.zeros(b * na), np.zeros(b * na, bool)]
    return (
        np.zeros(b * D), terms.ax, terms.ay, terms.heading, terms.moving, *out,
        shape or (b, na, 1, D, EGO_DIM, OTHER_DIM),
        ego_fields or lookahead._STEP_EGO_FIELDS, nb_fields or lookahead._STEP_NB_FIELDS,
        (False, True, True), (1.0,) * 16,
    )  # fmt: skip


def _free_runs_call(shape, fields=lookahead._CLEAR_FIELDS, n=2):
    return (
        np.zeros(n * D), np.ones(n, bool), np.zeros(n), np.zeros(n), shape, fields,
        (0.1, 0.5, 0.9),
    )  # fmt: skip


def _smoothness_call(shape, fields=(VX, VY, PSI, VPREF, DG)):
    return (
        np.zeros(2), np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(2), shape, fields,
        (1.0,) * 8,
    )  # fmt: skip


def _asked_call(shape):
    return (
        np.zeros(2), np.zeros(2, bool), np.zeros(2, bool), np.zeros(2, np.float32),
        np.zeros(2, np.int64), shape,
    )  # fmt: skip


#: Calls whose buffers match their dimensions only as the unguarded kernel computed the
#: sizes, wrapped (it went on to read and write far out of bounds), and what the kernel
#: must say of them.
WRAPPING_CALLS = {
    # B = 2**61 + 1 states: js, nxt, reward and terminal all wrap to one state's size.
    "step": (
        lambda: kernel.step(*_step_call((WRAPS, 8, 1, D, EGO_DIM, OTHER_DIM), b=1, na=8)),
        r"_step_kernel: shape too large: B \* D float64 must fit in \d+ bytes",
    ),
    # K = 2**61 + 1 slots: ego_dim + K * other_dim wraps to D, and N * K to N.
    "free_runs": (
        lambda: kernel.free_runs(*_free_runs_call((2, WRAPS, D, EGO_DIM, OTHER_DIM))),
        r"_step_kernel: inconsistent shape: D = 14; ego_dim \+ K \* other_dim "
        r"\(6 \+ 2305843009213693953 \* 8\) overflows",
    ),
    # D = 2**62 + 1: B * D wraps to B.
    "smoothness_cost": (
        lambda: kernel.smoothness_cost(*_smoothness_call((2, 1, 2 * WRAPS - 1))),
        r"_step_kernel: shape too large: B \* D float64",
    ),
    "asked": (
        lambda: kernel.asked(*_asked_call((2, 2 * WRAPS - 1))),
        r"_step_kernel: shape too large: N \* D float64",
    ),
    # A = 2**62 + 1 actions: B * A wraps to B.
    "scan": (
        lambda: kernel.scan(np.zeros(2), -1, np.zeros(2, np.int64), (2, 2 * WRAPS - 1)),
        r"_step_kernel: shape too large: B \* A float64",
    ),
}


@needs_kernel
@pytest.mark.parametrize("name", sorted(WRAPPING_CALLS))
def test_the_kernel_refuses_dimensions_whose_buffer_sizes_would_wrap(name):
    call, message = WRAPPING_CALLS[name]
    with pytest.raises(ValueError, match=message):
        call()


#: Dimensions, offsets and counts the kernel must refuse (the unguarded one took them
#: and read out of bounds, or refused them by the wrong name), and what it must say.
INCONSISTENT_CALLS = {
    "step: negative ego_dim": (
        lambda: kernel.step(*_step_call((2, 3, 1, D, -6, D + 6))),
        r"_step_kernel: shape's ego_dim must be >= 0; got -6",
    ),
    "step: an ego field past the ego block": (
        lambda: kernel.step(*_step_call(ego_fields=(*lookahead._STEP_EGO_FIELDS[:5], D))),
        r"_step_kernel: ego_fields\[5\] = 14 is not an offset in the ego block \(ego_dim\) "
        r"\(0 <= offset < 6\)",
    ),
    "step: a negative neighbour field": (
        lambda: kernel.step(*_step_call(nb_fields=(-1, *lookahead._STEP_NB_FIELDS[1:]))),
        r"_step_kernel: nb_fields\[0\] = -1 is not an offset in the neighbour block",
    ),
    "step: 5 B A floats of work wrap": (
        lambda: kernel.step(*_step_call((1, 2**58, 1, 2, 1, 1), (0,) * 6, (0,) * 8)),
        r"_step_kernel: shape too large: 5 \* B \* A \(the work\) float64",
    ),
    "free_runs: a neighbour field past the block": (
        lambda: kernel.free_runs(
            *_free_runs_call((2, 1, D, EGO_DIM, OTHER_DIM), (*lookahead._CLEAR_FIELDS[:9], 8))
        ),
        r"_step_kernel: fields\[9\] = 8 is not an offset in the neighbour block",
    ),
    "smoothness_cost: a field past the joint state": (
        lambda: kernel.smoothness_cost(*_smoothness_call((2, 1, 1), (0, 0, 0, 0, 1))),
        r"_step_kernel: fields\[4\] = 1 is not an offset in the joint state \(D\)",
    ),
    "scan: no actions": (
        lambda: kernel.scan(np.zeros(0), -1, np.zeros(2, np.int64), (2, 0)),
        r"_step_kernel: shape's A must be >= 1; got 0",
    ),
    "scan: stand below -1": (
        lambda: kernel.scan(np.zeros(6), -2, np.zeros(2, np.int64), (2, 3)),
        r"_step_kernel: stand is not an action: -2; expected 0 <= stand < A = 3, or -1 for none",
    ),
    "scores: n beyond the states": (
        lambda: kernel.scores(
            *(np.zeros(6),) * 2,
            np.zeros(6, bool),
            np.zeros(6),
            np.zeros(7, np.int64),
            np.zeros(7),
            np.zeros(6),
            7,
        ),  # fmt: skip
        r"_step_kernel: n = 7; expected 0 <= n <= 6 \(the states of reward\)",
    ),
    "scores: reward not whole float64": (
        lambda: kernel.scores(
            np.zeros(17, np.uint8),
            np.zeros(2),
            np.zeros(2, bool),
            np.zeros(2),
            np.zeros(0, np.int64),
            np.zeros(0),
            np.zeros(2),
            0,
        ),  # fmt: skip
        r"_step_kernel: reward holds 17 bytes; expected 2 float64",
    ),
}


@needs_kernel
@pytest.mark.parametrize("name", sorted(INCONSISTENT_CALLS))
def test_the_kernel_refuses_negative_or_inconsistent_dimensions_by_name(name):
    call, message = INCONSISTENT_CALLS[name]
    with pytest.raises(ValueError, match=message):
        call()
