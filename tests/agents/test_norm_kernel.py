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
from crowdnav_gym.joint_state import BON, DA, DG, EGO_DIM, OTHER_DIM, OVX, OVY, PHI, PX, PY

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
    args += [(PX, PY, OVX, OVY, DA, PHI, BON, DG), 1.0, False, False, 2.0, (0.0,) * 12]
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
