"""The compiled R_norm (agents/_norm_kernel.c) against the numpy path it replaces."""

import shutil
import sysconfig

import numpy as np
import pytest
from kernel_scenes import dense_states, positions

import agents
from agents import lookahead
from agents.lookahead import Lookahead
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.joint_state import (
    BON,
    DA,
    DG,
    EGO_DIM,
    OTHER_DIM,
    OVX,
    OVY,
    PHI,
    PSI,
    PX,
    PY,
    VPREF,
)

kernel = lookahead._norm_kernel
needs_kernel = pytest.mark.skipif(kernel is None, reason="agents._norm_kernel is not built")


def test_the_install_builds_the_kernel_where_a_c_compiler_is_found():
    compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
    if shutil.which(compiler) is None:
        pytest.skip(f"no C compiler ({compiler}); the numpy path runs instead")
    assert kernel is not None, "pip install -e . should have built agents._norm_kernel"


def both_paths(monkeypatch, fn):
    compiled = fn()
    with monkeypatch.context() as m:
        m.setattr(lookahead, "_norm_kernel", None)
        numpy = fn()
    return compiled, numpy


@needs_kernel
@pytest.mark.parametrize("norm", ["left", "right"])
@pytest.mark.parametrize("slots", [1, 3, 6])  # six slots: the slots beyond reach are dropped
@pytest.mark.parametrize(
    "horizons",
    [{"horizon": 2.0}, {"horizon": 4.0, "horizon_distance": 2.0, "norm_window": 0.5}],
)
def test_the_kernel_computes_r_norm_bit_for_bit_as_numpy(norm, slots, horizons, monkeypatch):
    cfg = CrowdNavConfig(num_agents=slots + 1, num_slots=slots, norm=norm)
    la = Lookahead(cfg, **horizons)
    js = dense_states(np.random.default_rng(slots), 400, slots)
    rows = np.repeat(np.arange(0, 400, 3), 4)
    acts = np.tile([0, 17, 40, 45], len(rows) // 4)

    def run():
        return la.norm_penalty(js), la.norm_penalty(js, rows, acts), la.step(js)

    (grid, pairs, step), (grid_np, pairs_np, step_np) = both_paths(monkeypatch, run)
    assert (grid < 0).mean() > 0.02  # many states in a set, so the test can fail
    assert np.array_equal(grid, grid_np) and np.array_equal(pairs, pairs_np)
    assert np.array_equal(pairs, grid[rows, acts])
    for a, b in zip(step, step_np, strict=True):
        assert np.array_equal(a, b)


@needs_kernel
@pytest.mark.parametrize("norm", ["left", "right"])
@pytest.mark.parametrize("slots", [1, 3])
def test_the_kernel_strikes_off_the_same_free_runs_as_numpy(norm, slots, monkeypatch):
    cfg = CrowdNavConfig(num_agents=slots + 1, num_slots=slots, norm=norm)
    la = Lookahead(cfg, horizon=4.0, horizon_distance=2.0)
    rng = np.random.default_rng(10 + slots)
    nxt = la.step(dense_states(rng, 300, slots))[0]

    def run():
        return la.free_run_values(nxt)

    (free, values), (free_np, values_np) = both_paths(monkeypatch, run)
    plain = Lookahead(cfg.replace(norm="none"), horizon=4.0, horizon_distance=2.0)
    clear = plain.free_run_values(nxt)[0]
    # Many runs clear of contact, and the norm's test strikes off some of them.
    assert free.sum() > 1000 and (clear & ~free).sum() > 100
    assert np.array_equal(free, free_np) and np.array_equal(values, values_np)


@needs_kernel
@pytest.mark.parametrize("name", ["sa-cadrl-right", "sa-cadrl-left"])
def test_the_kernel_leaves_the_shipped_norm_policies_trajectories_as_they_are(name, monkeypatch):
    cfg = CrowdNavConfig(num_agents=4)
    policy = agents.load_policy(name, cfg)
    cases = scenarios.test_set(3, 4, 5, cfg, True, 0.3)

    compiled, numpy = both_paths(monkeypatch, lambda: positions(policy, cases, cfg))
    for a, b in zip(compiled, numpy, strict=True):
        assert np.array_equal(a, b)


@needs_kernel
def test_the_kernel_refuses_buffers_of_the_wrong_size():
    b, na, k, t, d = 2, 3, 1, 2, EGO_DIM + OTHER_DIM
    args = [np.zeros(b * d), np.zeros(b * na), np.zeros(b * na), np.zeros(b * na)]
    args += [np.zeros(t), np.zeros(0), np.zeros(b * na), (b, na, k, t, d, EGO_DIM, OTHER_DIM)]
    args += [(PX, PY, OVX, OVY, DA, PHI, BON, DG), 1.0, False, False, 2.0, (0.0,) * 13]
    assert kernel.counts(*args) == 0
    short = list(args)
    short[1] = np.zeros(b * na - 1)
    with pytest.raises(ValueError, match="heading holds 40 bytes; expected 6 float64"):
        kernel.counts(*short)
    wrong = list(args)
    wrong[7] = (b, na, k, t, d + 1, EGO_DIM, OTHER_DIM)
    with pytest.raises(ValueError, match="_norm_kernel"):
        kernel.counts(*wrong)
    with pytest.raises(TypeError):
        kernel.counts(*args[:-1])


def test_without_the_kernel_the_policies_act_by_numpy_with_the_same_choice():
    import subprocess
    import sys

    # As after an install that found no C compiler: the module cannot be imported.
    script = (
        "import sys\n"
        "sys.modules['agents._norm_kernel'] = sys.modules['agents._step_kernel'] = None\n"
        "import numpy as np, agents\n"
        "p = agents.load_policy('sa-cadrl-right')\n"
        "from crowdnav_gym import CrowdNavEnv\n"
        "env = CrowdNavEnv(config=p.config); obs, _ = env.reset(seed=3)\n"
        "la = p.lookahead\n"
        "print(la.compiled_norm or la.compiled_step_for(obs.astype(float)),"
        " [int(p.act(env.step(40)[0])) for _ in range(20)])\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, check=True
    ).stdout.split(maxsplit=1)
    assert out[0] == "False"
    policy = agents.load_policy("sa-cadrl-right")
    from crowdnav_gym import CrowdNavEnv

    env = CrowdNavEnv(config=policy.config)
    env.reset(seed=3)
    assert out[1].strip() == str([int(policy.act(env.step(40)[0])) for _ in range(20)])


@needs_kernel
def test_float32_joint_states_take_the_numpy_path_and_its_rounding(monkeypatch):
    cfg = CrowdNavConfig(num_agents=4, num_slots=3, norm="right")
    la = Lookahead(cfg, horizon=2.0)
    js = dense_states(np.random.default_rng(7), 200, 3).astype(np.float32)
    called = []
    monkeypatch.setattr(la, "_compiled_norm_penalty", lambda *a: called.append(a))
    penalty = la.norm_penalty(js)
    assert not called and (penalty < 0).any()
    monkeypatch.setattr(lookahead, "_norm_kernel", None)
    assert np.array_equal(penalty, la.norm_penalty(js))


#: Times 8 (a float64's bytes) this is 8 more than a multiple of 2**64, so that a size it
#: enters wraps to a small one.
WRAPS = 2**61 + 1
D = EGO_DIM + OTHER_DIM
FIELDS = (PX, PY, OVX, OVY, DA, PHI, BON, DG)


def _counts_call(shape, fields=FIELDS, b=2, na=3, t=2):
    """kernel.counts' arguments for buffers of b states, na actions and t samples."""
    return (
        np.zeros(b * D), *(np.zeros(b * na),) * 3, np.zeros(t), np.zeros(0), np.zeros(b * na),
        shape, fields, 1.0, False, False, 2.0, (0.0,) * 13,
    )  # fmt: skip


def _penalties_call(shape, b=2, na=3, per_agent=False, interval=0.25):
    """kernel.penalties' arguments for buffers of b states and na actions."""
    return (
        np.zeros(b * D), *(np.zeros(na),) * 3, np.zeros(na, bool), np.zeros(2), np.zeros(b * na),
        shape, FIELDS, 1.0, per_agent, False, (2.0, 2.0, interval, 1.0, 8.0, 0.0), 1.0,
        (0.0,) * 13,
    )  # fmt: skip


def _meet_call(shape, fields=(PX, PY, OVX, OVY, PHI, BON, DG, VPREF), n=2):
    js = np.zeros(n * D)
    js[DG::D] = 5.0  # beyond the goal margin: every neighbour is looked at
    return (js, np.zeros(n), np.ones(n, bool), shape, fields, 1.0, 1e-12, (0.0,) * 13)


#: Calls whose buffers match their dimensions only as the unguarded kernel computed the
#: sizes, wrapped (it went on to read and write far out of bounds, or to ask for 2**61
#: bytes), and what the kernel must say of them.
WRAPPING_CALLS = {
    # K = 2**61 + 1 slots: ego_dim + K * other_dim wraps to D.
    "counts: K": (
        lambda: kernel.counts(*_counts_call((2, 3, WRAPS, 2, D, EGO_DIM, OTHER_DIM))),
        r"_norm_kernel: inconsistent shape: D = 14; ego_dim \+ K \* other_dim "
        r"\(6 \+ 2305843009213693953 \* 8\) overflows",
    ),
    # T = 2**61 + 2 samples: times' size wraps to two samples'.
    "counts: T": (
        lambda: kernel.counts(*_counts_call((2, 3, 1, WRAPS + 1, D, EGO_DIM, OTHER_DIM))),
        r"_norm_kernel: shape too large: T float64 must fit in \d+ bytes",
    ),
    # B = 2**61 + 1 states: js, heading, ux, uy and out wrap to one state's size.
    "counts: B": (
        lambda: kernel.counts(*_counts_call((WRAPS, 8, 1, 2, D, EGO_DIM, OTHER_DIM), b=1, na=8)),
        r"_norm_kernel: shape too large: B \* D float64",
    ),
    "penalties: B": (
        lambda: kernel.penalties(
            *_penalties_call((WRAPS, 3, 1, D, EGO_DIM, OTHER_DIM, VPREF, PSI), b=1)
        ),
        r"_norm_kernel: shape too large: B \* D float64",
    ),
    "free_runs_meet_sets: K": (
        lambda: kernel.free_runs_meet_sets(*_meet_call((2, WRAPS, D, EGO_DIM, OTHER_DIM))),
        r"_norm_kernel: inconsistent shape: D = 14; ego_dim \+ K \* other_dim .* overflows",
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
    "counts: negative other_dim": (
        lambda: kernel.counts(*_counts_call((2, 3, 1, 2, D, D + 8, -8))),
        r"_norm_kernel: shape's other_dim must be >= 0; got -8",
    ),
    "counts: d_g past the ego block": (
        lambda: kernel.counts(*_counts_call((2, 3, 1, 2, D, EGO_DIM, OTHER_DIM), (*FIELDS[:7], D))),
        r"_norm_kernel: fields\[7\] = 14 is not an offset in the ego block \(ego_dim\) "
        r"\(0 <= offset < 6\)",
    ),
    "penalties: v_pref past the ego block": (
        lambda: kernel.penalties(*_penalties_call((2, 3, 1, D, EGO_DIM, OTHER_DIM, 99, PSI))),
        r"_norm_kernel: shape's \(v_pref, psi\) offsets\[0\] = 99 is not an offset in the "
        r"ego block",
    ),
    # Each agent's horizon comes to 0 s in intervals of 0 s: no count of samples (the
    # unguarded kernel converted the NaN to an integer, which C leaves undefined).
    "penalties: NaN samples": (
        lambda: kernel.penalties(
            *_penalties_call(
                (2, 3, 1, D, EGO_DIM, OTHER_DIM, VPREF, PSI), per_agent=True, interval=0.0
            )
        ),
        r"_norm_kernel: horizons give -?nan samples; expected 0 to 2 \(the times held\)",
    ),
    "free_runs_meet_sets: a negative neighbour field": (
        lambda: kernel.free_runs_meet_sets(
            *_meet_call((2, 1, D, EGO_DIM, OTHER_DIM), (-3, PY, OVX, OVY, PHI, BON, DG, VPREF))
        ),
        r"_norm_kernel: fields\[0\] = -3 is not an offset in the neighbour block",
    ),
}


@needs_kernel
@pytest.mark.parametrize("name", sorted(INCONSISTENT_CALLS))
def test_the_kernel_refuses_negative_or_inconsistent_dimensions_by_name(name):
    call, message = INCONSISTENT_CALLS[name]
    with pytest.raises(ValueError, match=message):
        call()


@needs_kernel
@pytest.mark.parametrize("norm", ["left", "right"])
def test_the_kernel_reads_rounding_as_no_side_as_numpy_does(norm, monkeypatch):
    # A neighbour dead ahead but for the goal frame's rounding (p~y = +-1e-16), coming
    # head-on, and one standing across the agent's path 1 m ahead (v~ = 0): neither is on
    # a side, so walking straight on pays no R_norm, in C as in numpy.
    from crowdnav_gym.joint_state import EGO_DIM, OR, VPREF, R

    cfg = CrowdNavConfig(num_agents=2, num_slots=1, norm=norm)
    la = Lookahead(cfg, horizon=2.0)
    js = np.zeros((4, EGO_DIM + 8))
    js[:, DG], js[:, VPREF], js[:, R] = 8.0, 1.0, 0.3
    nb = js[:, EGO_DIM:]
    nb[:, OR], nb[:, BON] = 0.3, 1.0
    nb[:2, PX], nb[:2, PY], nb[:2, OVX], nb[:2, PHI] = 4.0, [1e-16, -1e-16], -1.0, np.pi
    nb[2:, PX], nb[2:, PY], nb[2:, PHI] = 1.0, [1e-16, -0.0], [-np.pi / 2, np.pi / 2]
    nb[:, DA] = np.hypot(nb[:, PX], nb[:, PY])
    straight = int(np.flatnonzero((la.actions_np[:, 0] == 1.0) & (la.actions_np[:, 1] == 0.0))[0])
    compiled, numpy = both_paths(monkeypatch, lambda: la.norm_penalty(js))
    assert np.array_equal(compiled, numpy)
    assert not compiled[:, straight].any()
