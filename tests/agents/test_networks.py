import functools
import math
import os
import stat

import gymnasium as gym
import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from agents.networks import (
    EGO_OFFSET,
    EGO_SCALE,
    OTHER_SCALE,
    CADRLValueNet,
    SymmetricFeaturesExtractor,
    SymmetricLayer,
    SymmetricValueNet,
    pairwise_joint_states,
)
from agents.sb3 import ValueNetPolicy
from agents.weights_io import check_slots, load_network, save_network
from crowdnav_gym.joint_state import EGO_DIM, OTHER_DIM

SETTINGS = settings(max_examples=30, deadline=None)


@functools.cache
def sym_net(k: int) -> SymmetricValueNet:
    torch.manual_seed(k)
    return SymmetricValueNet(num_slots=k).eval()


@functools.cache
def extractor(k: int) -> SymmetricFeaturesExtractor:
    torch.manual_seed(100 + k)
    box = gym.spaces.Box(-np.inf, np.inf, shape=(EGO_DIM + OTHER_DIM * k,), dtype=np.float32)
    return SymmetricFeaturesExtractor(box, features_dim=32)


def joint_states(seed: int, k: int, lead: tuple[int, ...] = ()) -> torch.Tensor:
    """Random joint states on the features' natural scales."""
    g = torch.Generator().manual_seed(seed)
    scale = torch.tensor(EGO_SCALE + OTHER_SCALE * k)
    return torch.randn(*lead, EGO_DIM + OTHER_DIM * k, generator=g) * scale


def permute_slots(js: torch.Tensor, perm: list[int]) -> torch.Tensor:
    k = len(perm)
    nb = js[..., EGO_DIM:].reshape(*js.shape[:-1], k, OTHER_DIM)[..., perm, :]
    return torch.cat([js[..., :EGO_DIM], nb.flatten(-2)], dim=-1)


slot_perms = st.integers(1, 6).flatmap(
    lambda k: st.tuples(st.just(k), st.permutations(list(range(k))))
)


@SETTINGS
@given(kp=slot_perms, seed=st.integers(0, 2**31 - 1))
def test_value_invariant_to_neighbour_permutation(kp, seed):
    k, perm = kp
    net, js = sym_net(k), joint_states(seed, k, (4,))
    with torch.no_grad():
        torch.testing.assert_close(net(permute_slots(js, perm)), net(js), rtol=1e-5, atol=1e-5)


@SETTINGS
@given(kp=slot_perms, seed=st.integers(0, 2**31 - 1))
def test_extractor_invariant_to_neighbour_permutation(kp, seed):
    k, perm = kp
    ext, js = extractor(k), joint_states(seed, k, (3,))
    with torch.no_grad():
        torch.testing.assert_close(ext(permute_slots(js, perm)), ext(js), rtol=1e-5, atol=1e-5)


@SETTINGS
@given(kp=slot_perms, seed=st.integers(0, 2**31 - 1))
def test_symmetric_layer_is_equivariant(kp, seed):
    k, perm = kp
    torch.manual_seed(0)
    layer = SymmetricLayer(EGO_DIM, OTHER_DIM, 7)
    g = torch.Generator().manual_seed(seed)
    e, n = torch.randn(2, EGO_DIM, generator=g), torch.randn(2, k, OTHER_DIM, generator=g)
    with torch.no_grad():
        eo, no = layer(e, n)
        eo_p, no_p = layer(e, n[:, perm])
    torch.testing.assert_close(eo_p, eo, rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(no_p, no[:, perm], rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("k", [1, 2, 3, 5])
def test_symmetric_layer_equals_fig4a_block_matrix(k):
    """The fast form equals the literal tied block weight matrix of Fig. 4a."""
    torch.manual_seed(k)
    u = 5
    layer = SymmetricLayer(EGO_DIM, OTHER_DIM, u)
    a, c = layer.ego.weight.detach().split(u)
    b_e, b_n = layer.ego.bias.detach().split(u)
    d = layer.self_nb.weight.detach()
    b, f = layer.pool_nb.weight.detach().split(u)
    rows = [torch.cat([a] + [b / k] * k, dim=1)]
    for j in range(k):
        blocks = [c] + [d if i == j else f / (k - 1) for i in range(k)]
        rows.append(torch.cat(blocks, dim=1))
    w = torch.cat(rows, dim=0)
    bias = torch.cat([b_e] + [b_n] * k)
    x = torch.randn(3, EGO_DIM + OTHER_DIM * k)
    want = x @ w.T + bias
    with torch.no_grad():
        eo, no = layer(x[:, :EGO_DIM], x[:, EGO_DIM:].reshape(3, k, OTHER_DIM))
    torch.testing.assert_close(torch.cat([eo, no.flatten(1)], dim=1), want)


def test_value_depends_on_every_block_and_on_ego_vs_neighbour_roles():
    net, js = sym_net(3), joint_states(1, 3, (1,))
    with torch.no_grad():
        base = net(js)
        for i in range(js.shape[-1]):
            bumped = js.clone()
            bumped[..., i] += 1.0
            assert not torch.allclose(net(bumped), base), f"feature {i} ignored"
        # Ego and neighbour weights are not tied: swapping roles changes the value.
        swapped = js.clone()
        swapped[..., :EGO_DIM] = js[..., EGO_DIM : 2 * EGO_DIM]
        swapped[..., EGO_DIM : 2 * EGO_DIM] = js[..., :EGO_DIM]
        assert not torch.allclose(net(swapped), base)


@pytest.mark.parametrize("lead", [(), (1,), (7,), (4, 5), (10, 56)])
def test_output_shapes(lead):
    with torch.no_grad():
        assert sym_net(3)(joint_states(0, 3, lead)).shape == lead
        assert CADRLValueNet()(joint_states(0, 1, lead)).shape == lead
        if lead:
            assert extractor(2)(joint_states(0, 2, lead)).shape == (*lead, 32)


def test_batched_rows_match_single_rows():
    net, js = sym_net(3), joint_states(3, 3, (10, 56))
    with torch.no_grad():
        batch = net(js)
        torch.testing.assert_close(batch[4, 17], net(js[4, 17]), rtol=1e-5, atol=1e-6)


def test_float64_input_is_accepted():
    js = joint_states(0, 3, (2,))
    with torch.no_grad():
        torch.testing.assert_close(sym_net(3)(js.double()), sym_net(3)(js))


def test_wrong_input_width_is_rejected():
    with pytest.raises(ValueError, match=r"\(\.\.\., 30\)"):
        sym_net(3)(torch.zeros(2, 22))
    with pytest.raises(ValueError, match=r"\(\.\.\., 14\)"):
        CADRLValueNet()(torch.zeros(2, 22))


def test_architecture_sizes():
    net = SymmetricValueNet(num_slots=3)
    assert net.num_slots == 3
    widths = [m.out_features for m in net.head if isinstance(m, torch.nn.Linear)]
    assert widths == [100, 50, 1]
    assert len(net.encoder.layers) == 2
    assert net.encoder.out_dim == 100
    cadrl = CADRLValueNet()
    widths = [m.out_features for m in cadrl.mlp if isinstance(m, torch.nn.Linear)]
    assert widths == [150, 100, 100, 1]
    assert cadrl.mlp[0].in_features == 14
    assert cadrl.num_slots is None


def test_normalisation_is_fixed_buffers():
    net = SymmetricValueNet(num_slots=2)
    names = {n for n, _ in net.named_parameters()}
    assert not any("offset" in n or "scale" in n for n in names)
    state = net.state_dict()
    assert state["encoder.norm.ego_offset"].tolist() == pytest.approx(EGO_OFFSET)
    assert state["encoder.norm.other_scale"][-2].item() == pytest.approx(math.pi)
    # Normalising must actually change the input seen by the first layer.
    e, n = net.encoder.norm(torch.tensor([EGO_OFFSET]), torch.ones(1, 2, OTHER_DIM))
    assert torch.count_nonzero(e) == 0
    assert torch.allclose(n[..., 0], torch.tensor(1 / 5.0))
    with pytest.raises(ValueError, match="ego_scale"):
        SymmetricValueNet(ego_scale=[1.0] * 5)
    with pytest.raises(ValueError, match="positive"):
        CADRLValueNet(other_scale=[0.0] * 8)


def test_pairwise_joint_states_feed_cadrl():
    js = joint_states(5, 3, (2,))
    pairs = pairwise_joint_states(js)
    assert pairs.shape == (2, 3, 14)
    torch.testing.assert_close(pairs[1, 2, :EGO_DIM], js[1, :EGO_DIM])
    torch.testing.assert_close(pairs[1, 2, EGO_DIM:], js[1, EGO_DIM + 16 : EGO_DIM + 24])
    with torch.no_grad():
        assert CADRLValueNet()(pairs).shape == (2, 3)


@pytest.mark.parametrize("shape", [(5,), (6,), (13,), (15,), (2, 14)])
def test_extractor_rejects_bad_observation_shapes(shape):
    box = gym.spaces.Box(-1.0, 1.0, shape=shape, dtype=np.float32)
    with pytest.raises(ValueError, match=r"6 \+ 8\*K|1-D Box"):
        SymmetricFeaturesExtractor(box)


def test_extractor_default_features_dim_and_slots():
    box = gym.spaces.Box(-1.0, 1.0, shape=(6 + 8 * 4,), dtype=np.float32)
    ext = SymmetricFeaturesExtractor(box, block_units=16)
    assert ext.features_dim == 32 and ext.num_slots == 4
    assert ext(torch.zeros(3, 38)).shape == (3, 32)


def test_extractor_trains_inside_sb3_ppo():
    from stable_baselines3 import PPO

    class Toy(gym.Env):
        observation_space = gym.spaces.Box(-5.0, 5.0, shape=(22,), dtype=np.float32)
        action_space = gym.spaces.Discrete(3)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, True, False, {}

    kwargs = {
        "features_extractor_class": SymmetricFeaturesExtractor,
        "features_extractor_kwargs": {"features_dim": 16, "block_units": 8},
    }
    model = PPO(
        "MlpPolicy", Toy(), n_steps=16, batch_size=8, n_epochs=1, policy_kwargs=kwargs, device="cpu"
    )
    model.learn(16)
    assert isinstance(model.policy.features_extractor, SymmetricFeaturesExtractor)


def test_value_net_policy_in_ppo_is_refused_with_the_way_to_use_the_net_there():
    from stable_baselines3 import PPO

    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1)
    with pytest.raises(TypeError, match="use_sde.*SymmetricFeaturesExtractor"):
        PPO(ValueNetPolicy, env, device="cpu")


def test_one_joint_state_and_a_560_row_batch_run():
    # The 560-row batch is 10 agents x 56 candidate actions; no timing assert on purpose.
    net = sym_net(3)
    with torch.no_grad():
        assert net(joint_states(0, 3)).shape == ()
        assert net(joint_states(0, 3, (560,))).shape == (560,)


# --- weight files -------------------------------------------------------------------


@pytest.mark.parametrize(
    "make",
    [
        lambda: SymmetricValueNet(num_slots=2, block_units=9, hidden=(11, 7)),
        lambda: SymmetricValueNet(num_slots=3, ego_offset=[0.5] * 6),
        lambda: CADRLValueNet(hidden=(13, 12, 11)),
    ],
)
def test_save_load_roundtrip(tmp_path, make):
    torch.manual_seed(0)
    net = make()
    meta = {"episodes": 700, "norm": "right", "gamma": 0.97, "sizes": (1, 2)}
    path = save_network(net, tmp_path / "sub" / "net.pt", meta)
    loaded, got = load_network(path)
    assert type(loaded) is type(net)
    assert got == {"episodes": 700, "norm": "right", "gamma": 0.97, "sizes": [1, 2]}
    assert loaded.config() == net.config()
    k = net.num_slots or 1
    x = joint_states(9, k, (6,))
    with torch.no_grad():
        assert torch.equal(loaded(x), net(x))
    # Plain weights_only loading works: nothing pickled beyond tensors and JSON types.
    raw = torch.load(path, weights_only=True)
    assert raw["class"] == type(net).__name__
    assert not list(tmp_path.glob("sub/*.tmp"))


@pytest.mark.skipif(os.name != "posix", reason="file modes are POSIX")
def test_a_weight_file_gets_the_mode_a_plain_write_gives(tmp_path):
    """Written through a private temporary file, it must not stay private (0600) while
    its record and checkpoint beside it are readable."""
    old = os.umask(0o022)
    try:
        path = save_network(CADRLValueNet(), tmp_path / "net.pt")
        plain = tmp_path / "plain.json"
        plain.write_text("{}")
    finally:
        os.umask(old)
    assert stat.S_IMODE(path.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode) == 0o644


def test_load_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.pt"):
        load_network(tmp_path / "nope.pt")


def test_load_corrupt_file(tmp_path):
    p = tmp_path / "junk.pt"
    p.write_bytes(b"this is not a torch file")
    with pytest.raises(ValueError, match="junk.pt.*not a readable weight file"):
        load_network(p)
    good = save_network(CADRLValueNet(), tmp_path / "trunc.pt")
    good.write_bytes(good.read_bytes()[:200])
    with pytest.raises(ValueError, match="trunc.pt.*not a readable weight file"):
        load_network(good)


def test_load_not_a_weight_file(tmp_path):
    p = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(3)}, p)
    with pytest.raises(ValueError, match="other.pt is not a crowdnav-gym-weights file"):
        load_network(p)
    torch.save([1, 2, 3], p)
    with pytest.raises(ValueError, match="other.pt is not a crowdnav-gym-weights file"):
        load_network(p)


def _tampered(tmp_path, **changes):
    p = save_network(
        SymmetricValueNet(num_slots=2, block_units=4, hidden=(5,)), tmp_path / "net.pt"
    )
    data = torch.load(p, weights_only=True)
    data.update(changes)
    torch.save(data, p)
    return p


def test_load_unknown_class(tmp_path):
    p = _tampered(tmp_path, **{"class": "GA3CNet"})
    with pytest.raises(ValueError, match="net.pt holds an unknown network class 'GA3CNet'"):
        load_network(p)


def test_load_state_dict_mismatch(tmp_path):
    p = _tampered(tmp_path, kwargs={"num_slots": 2, "block_units": 6, "hidden": [5]})
    with pytest.raises(ValueError, match="net.pt: state dict does not match SymmetricValueNet"):
        load_network(p)
    data = torch.load(p, weights_only=True)
    data["kwargs"]["block_units"] = 4
    del data["state_dict"]["head.0.weight"]
    torch.save(data, p)
    with pytest.raises(ValueError, match="state dict does not match.*head.0.weight"):
        load_network(p)


def test_load_bad_kwargs(tmp_path):
    p = _tampered(tmp_path, kwargs={"num_slots": 2, "depth": 9})
    with pytest.raises(ValueError, match="net.pt: cannot build SymmetricValueNet"):
        load_network(p)


def test_load_missing_keys(tmp_path):
    p = tmp_path / "net.pt"
    torch.save({"format": "crowdnav-gym-weights", "version": 1}, p)
    with pytest.raises(ValueError, match="net.pt is an incomplete weight file"):
        load_network(p)


def test_save_rejects_bad_metadata_and_classes(tmp_path):
    with pytest.raises(ValueError, match="metadata must be JSON"):
        save_network(CADRLValueNet(), tmp_path / "a.pt", {"t": torch.zeros(1)})
    with pytest.raises(ValueError, match="cannot save a Linear"):
        save_network(torch.nn.Linear(2, 2), tmp_path / "b.pt")
    assert not list(tmp_path.iterdir())


def test_check_slots(tmp_path):
    check_slots(SymmetricValueNet(num_slots=3), 3)
    check_slots(CADRLValueNet(), 7)
    with pytest.raises(ValueError, match=r"has 3 neighbour slots but the env has num_slots=5"):
        check_slots(SymmetricValueNet(num_slots=3), 5)
    p = save_network(
        SymmetricValueNet(num_slots=2, block_units=4, hidden=(5,)), tmp_path / "two.pt"
    )
    assert load_network(p, num_slots=2)[0].num_slots == 2
    with pytest.raises(ValueError, match=r"two.pt\) has 2 neighbour slots.*num_slots=4"):
        load_network(p, num_slots=4)


@pytest.mark.parametrize("k", [1, 3])
def test_gradients_reach_every_parameter(k):
    torch.manual_seed(0)
    net = SymmetricValueNet(num_slots=k, block_units=8, hidden=(8,))
    net(joint_states(0, k, (16,))).sum().backward()
    for name, p in net.named_parameters():
        if k == 1 and name.endswith("pool_nb.weight"):
            # With one slot, F (the rows after the first block_units) has no input.
            assert torch.count_nonzero(p.grad[8:]) == 0
            assert torch.count_nonzero(p.grad[:8]) > 0, name
            continue
        assert p.grad is not None and torch.count_nonzero(p.grad) > 0, name


def test_on_env_joint_states_with_virtual_agents():
    from crowdnav_gym.joint_state import joint_states as env_joint_states

    rng = np.random.default_rng(0)
    n = 3  # two neighbours each: the third slot of a 3-slot net is virtual
    js = env_joint_states(
        rng.uniform(-4, 4, (n, 2)),
        rng.uniform(-1, 1, (n, 2)),
        rng.uniform(0.2, 0.5, n),
        rng.uniform(-4, 4, (n, 2)),
        rng.uniform(0.3, 1.8, n),
        rng.uniform(-3, 3, n),
        np.ones(n, dtype=bool),
        np.arange(n),
        num_slots=3,
    )
    x = torch.as_tensor(js, dtype=torch.float32)
    assert (x[:, EGO_DIM + 2 * OTHER_DIM + 7] == 0).all()  # slot 2 is virtual
    with torch.no_grad():
        v = sym_net(3)(x)
        assert v.shape == (n,) and torch.isfinite(v).all()
        torch.testing.assert_close(sym_net(3)(permute_slots(x, [2, 0, 1])), v)
