import re

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.vec_env import DummyVecEnv

from agents.rollout import simulate
from agents.sb3 import ValueNetPolicy, VLearning
from agents.sb3.experience import ExperienceSet, find_values
from agents.value_policy import DEFAULT_HORIZON_DISTANCE
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative


def small_env(**kw):
    return gym.make("CrowdNav-v0", num_agents=2, num_slots=1, **kw)


def test_values_of_a_straight_run_are_the_discounted_goal_reward():
    cfg = CrowdNavConfig(num_agents=1, num_slots=1)
    case = scenarios.Case([[0.0, 0.0]], [[5.0, 0.0]], [0.3], [1.0])
    ro = simulate(case, NonCooperative(), cfg, record_states=True)
    gamma = 0.9
    s, v, bad = find_values(ro, cfg, gamma, bootstrap=lambda x: np.zeros(len(x)))
    steps = len(v)
    assert steps == 50 and not bad.any()
    # arrival (+1) after 50 steps of 0.1 s at 1 m/s: value gamma^(t * v_pref) at t
    expected = gamma ** (0.1 * np.arange(steps - 1, -1, -1))
    assert np.allclose(v, expected, atol=1e-6)
    assert np.allclose(s[0, 0], 5.0)


def test_mirroring_flips_which_norm_is_penalised():
    cfg = CrowdNavConfig(num_agents=2, num_slots=1, norm="right", norm_penalty=-0.05)
    case = scenarios.passing(distance=10.03, offset=-0.6)  # would pass on the left
    ro = simulate(case, NonCooperative(), cfg, record_states=True)
    zero = lambda x: np.zeros(len(x))  # noqa: E731
    _, v_plain, _ = find_values(ro, cfg, 0.95, zero)
    _, v_mirror, _ = find_values(ro, cfg, 0.95, zero, mirror=True)
    left = cfg.replace(norm="left")
    _, v_left, _ = find_values(ro, left, 0.95, zero)
    assert v_mirror[0] > v_plain[0]  # mirrored, agent 0 passes on the right: no penalty
    assert np.allclose(v_mirror, v_left)


def test_time_outs_bootstrap_from_the_target_network():
    cfg = CrowdNavConfig(num_agents=1, num_slots=1, time_limit=1.0)
    case = scenarios.Case([[0.0, 0.0]], [[9.0, 0.0]], [0.3], [1.0])
    ro = simulate(case, NonCooperative(), cfg, record_states=True)
    _, v, _ = find_values(ro, cfg, 0.9, bootstrap=lambda x: np.full(len(x), 0.5))
    assert v[-1] == pytest.approx(0.9**0.1 * 0.5)


def test_experience_set_is_bounded_and_keeps_the_newest():
    e = ExperienceSet(5, 2)
    e.add(np.arange(14, dtype=np.float32).reshape(7, 2), np.arange(7, dtype=np.float32))
    assert len(e) == 5 and set(e.values.tolist()) == {2, 3, 4, 5, 6}
    s, v = e.sample(100, np.random.default_rng(0))
    assert np.all(s[:, 0] == 2 * v)


@pytest.mark.parametrize(
    ("kw", "field"),
    [
        ({"mirror_prob": 1.5}, "mirror_prob"),
        ({"cases_per_episode": 0}, "cases_per_episode"),
        ({"bad_fraction": -0.1}, "bad_fraction"),
        ({"max_agents": 1}, "max_agents"),
        ({"symmetric_fraction": 1.2}, "symmetric_fraction"),
    ],
)
def test_bad_hyperparameters_raise(kw, field):
    with pytest.raises(ValueError, match=field):
        VLearning("ValueNetPolicy", small_env(), **kw)


def test_policy_rejects_a_mismatched_env():
    env = gym.make("CrowdNav-v0", action_type="continuous")
    with pytest.raises(ValueError, match="Discrete|action space"):
        VLearning("ValueNetPolicy", env)


def success_rate(policy, cases, cfg):
    return np.mean([simulate(c, policy, cfg).trajectory.reached.all() for c in cases])


class RandomPolicy:
    def __init__(self, cfg, seed=0):
        from agents.base import Policy

        class _R(Policy):
            rng = np.random.default_rng(seed)

            def act_batch(self, obs):
                return self.rng.integers(0, len(self.unit_actions), len(obs))

        self.p = _R(cfg)

    def __getattr__(self, k):
        return getattr(self.p, k)


def brisk_env(**kw):
    """Short, brisk scenes: a run of a few episodes takes seconds."""
    return small_env(area_size=6.0, min_travel=3.0, v_pref_range=(0.8, 1.2), **kw)


def tiny_model(env, seed=0, **settings):
    """VLearning at its smallest, from ``seed``, with ``settings`` overriding."""
    smallest = {
        "cases_per_episode": 1,
        "init_cases": 2,
        "init_epochs": 1,
        "eval_interval": 100,
        "gradient_steps": 1,
        "num_validation_cases": 1,
    }
    return VLearning("ValueNetPolicy", env, seed=seed, **{**smallest, **settings})


@pytest.mark.slow
def test_tiny_v_learning_run_learns(tmp_path):
    torch.manual_seed(0)
    env = brisk_env(norm="right", time_limit=12.0)
    model = tiny_model(
        env,
        cases_per_episode=2,
        init_cases=20,
        init_epochs=5,
        eval_interval=3,
        gradient_steps=5,
        num_validation_cases=2,
        tensorboard_log=str(tmp_path / "tb"),
    )
    assert np.isnan(model.validation_loss())  # no held-out pairs before line 1
    model.learn(6, progress_bar=True)
    losses = model.init_validation_loss
    assert len(losses) == 5 and losses[-1] < losses[0]
    assert len(model.eval_history) == 2 and "norm_preference" in model.eval_history[-1]
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))

    cfg = model.config
    cases = scenarios.test_set(15, 2, seed=99, config=cfg)
    learned = success_rate(model.value_policy, cases, cfg)
    random = success_rate(RandomPolicy(cfg).p, cases, cfg)
    assert learned > random

    # save -> load -> identical predictions, and the policy class reloads alone
    path = tmp_path / "model.zip"
    model.save(path)
    again = VLearning.load(path, env=env)
    obs = np.stack([env.reset(seed=s)[0] for s in range(5)])
    assert np.array_equal(model.predict(obs)[0], again.predict(obs)[0])
    # without an env, from the config saved with the model
    bare = VLearning.load(path)
    assert bare.config == model.config
    assert np.array_equal(model.predict(obs)[0], bare.predict(obs)[0])
    model.policy.save(tmp_path / "policy.pt")
    alone = ValueNetPolicy.load(tmp_path / "policy.pt")
    assert np.array_equal(alone.predict(obs)[0], model.predict(obs)[0])
    assert again.initialised and again.num_timesteps == 6


def _trained_weights(seed: int, torch_threads: int | None = None, reseed=None) -> dict:
    """The value network after a tiny run of Algorithm 1 from ``seed`` (and
    ``set_random_seed(reseed)`` before it, if given)."""
    if torch_threads is not None:
        torch.set_num_threads(torch_threads)
    env = brisk_env(norm="right", time_limit=12.0)
    model = tiny_model(env, seed=seed, cases_per_episode=2)
    if reseed is not None:
        model.set_random_seed(reseed)
        assert model.seed == reseed
    model.learn(4)
    return {k: v.clone() for k, v in model.policy.value_net.state_dict().items()}


def _same(a: dict, b: dict) -> bool:
    return all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.slow
def test_the_same_seed_trains_the_same_network_bit_for_bit():
    """Training cases, exploration, batches and initial weights all come from the seed:
    two runs from one seed end with equal weights, also on one torch thread against the
    default, and another seed ends elsewhere."""
    threads = torch.get_num_threads()
    try:
        first, again = _trained_weights(0), _trained_weights(0)
        one_thread = _trained_weights(0, torch_threads=1)
    finally:
        torch.set_num_threads(threads)
    assert _same(first, again) and _same(first, one_thread)
    assert not _same(first, _trained_weights(1))


@pytest.mark.slow
def test_set_random_seed_governs_the_training_that_follows():
    """SB3's ``set_random_seed`` after construction reseeds Algorithm 1's own draws too:
    it changes what is learnt, and the same call gives the same run."""
    plain = _trained_weights(0)
    reseeded = _trained_weights(0, reseed=7)
    assert not _same(plain, reseeded)
    assert _same(reseeded, _trained_weights(0, reseed=7))
    # Reseeding with the constructor's own seed replays the run from it.
    assert _same(plain, _trained_weights(0, reseed=0))
    with pytest.raises(ValueError, match="seed: got -3; allowed"):
        tiny_model(brisk_env()).set_random_seed(-3)


def test_n_step_targets_swap_the_tail_for_the_target_network():
    cfg = CrowdNavConfig(num_agents=1, num_slots=1)
    case = scenarios.Case([[0.0, 0.0]], [[5.0, 0.0]], [0.3], [1.0])
    ro = simulate(case, NonCooperative(), cfg, record_states=True)
    gamma, n = 0.9, 10
    _, v, _ = find_values(ro, cfg, gamma, bootstrap=lambda x: np.full(len(x), 0.25), n_step=n)
    d = gamma**0.1
    assert np.allclose(v[: 50 - n], d**n * 0.25, atol=1e-6)  # no reward in the first n
    assert np.allclose(v[50 - n :], d ** np.arange(n - 1, -1, -1), atol=1e-6)  # the end


def test_mirror_both_assimilates_each_trajectory_and_its_reflection():
    from crowdnav_gym.joint_state import mirror_joint_states

    model = VLearning("ValueNetPolicy", small_env(norm="right"), seed=0, mirror_both=True)
    model.initialise = lambda: None  # keep E empty: only the rollout below goes in
    cfg = model.config
    # Straight runs 1.2 m apart: no collision, one passes the other on its left.
    case = scenarios.passing(offset=1.2)
    ro = simulate(case, NonCooperative(), cfg, np.random.default_rng(0), record_states=True)
    assert not ro.trajectory.collided.any()
    model._assimilate([ro])
    plain, v_plain, _ = find_values(ro, cfg, model.gamma, model._bootstrap, False)
    flipped, v_flipped, _ = find_values(ro, cfg, model.gamma, model._bootstrap, True)
    n = len(plain)
    assert len(model.experience) == 2 * n
    assert np.allclose(model.experience.states[:n], plain)
    assert np.allclose(model.experience.states[n : 2 * n], mirror_joint_states(plain))
    # The right-handed penalty falls on one side only: the two halves differ in value.
    assert np.allclose(model.experience.values[n : 2 * n], v_flipped)
    assert not np.allclose(v_plain, v_flipped)


def test_training_cases_mix_in_symmetric_cases_in_the_share_asked():
    env = gym.make("CrowdNav-v0", num_agents=4, num_slots=3)
    model = VLearning("ValueNetPolicy", env, seed=3, symmetric_fraction=0.3, init_cases=0)
    cases = model._random_cases(300)
    symmetric = [c for c in cases if c.name in ("random-swap", "random-circle")]
    assert 0.22 < len(symmetric) / len(cases) < 0.38
    # p ~ U(2, n) holds for symmetric cases too.
    assert {c.num_agents for c in symmetric} == {2, 3, 4}
    plain = VLearning("ValueNetPolicy", env, seed=3, init_cases=0)._random_cases(50)
    assert all(c.name == "random" for c in plain)


def test_models_and_policies_saved_before_per_agent_horizons_keep_their_fixed_horizon(
    tmp_path,
):
    # A model or policy file saved before horizon_distance existed recorded at most its
    # fixed horizon; it must act as it did, not take the later per-agent default.
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1)
    model = VLearning("ValueNetPolicy", env, init_cases=0, seed=0)
    assert model.policy_kwargs["horizon_distance"] == DEFAULT_HORIZON_DISTANCE  # saved
    for key in ("horizon", "horizon_distance", "shortest_horizon"):
        del model.policy_kwargs[key]
    model.save(tmp_path / "old.zip")
    la = VLearning.load(tmp_path / "old.zip", env=env).policy.agent_policy.lookahead
    assert la.horizon_distance is None and la.horizon == 2.0
    model.policy.save(tmp_path / "policy.pt")
    saved = torch.load(tmp_path / "policy.pt", weights_only=False)
    del saved["data"]["horizon_distance"], saved["data"]["shortest_horizon"]
    saved["data"]["horizon"] = 1.5
    torch.save(saved, tmp_path / "old_policy.pt")
    la = ValueNetPolicy.load(tmp_path / "old_policy.pt").agent_policy.lookahead
    assert la.horizon_distance is None and la.horizon == 1.5
    # A current file keeps the per-agent horizons.
    la = ValueNetPolicy.load(tmp_path / "policy.pt").agent_policy.lookahead
    assert la.horizon_distance == DEFAULT_HORIZON_DISTANCE


def test_a_corrupt_policy_file_is_refused_by_name(tmp_path):
    bad = tmp_path / "policy.pt"
    bad.write_bytes(b"\x80\x02garbage")
    with pytest.raises(ValueError, match=f"{bad}: not a saved ValueNetPolicy"):
        ValueNetPolicy.load(bad)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"learning_rate": 0.0}, "learning_rate: got 0.0; allowed: (0, 1]"),
        ({"learning_rate": float("nan")}, "learning_rate: got nan"),
        ({"seed": -1}, "seed: got -1; allowed: None or [0, 2**32 - 1]"),
        ({"seed": 1.5}, "seed: got 1.5"),
        ({"batch_size": True}, "batch_size: got True"),
        ({"cases_per_episode": 2.5}, "cases_per_episode: got 2.5; allowed: an integer in [1, "),
        ({"init_epochs": 1.5}, "init_epochs: got 1.5; allowed: an integer in [0, "),
        ({"bad_fraction": float("nan")}, "bad_fraction: got nan; allowed: [0.0, 1.0]"),
    ],
)
def test_vlearning_refuses_bad_learning_rates_seeds_and_counts(kwargs, message):
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1)
    with pytest.raises(ValueError, match=re.escape(message)):
        VLearning("ValueNetPolicy", env, init_cases=0, **kwargs)


def test_update_settings_checks_every_setting_before_changing_any():
    env = gym.make("CrowdNav-v0", num_agents=2, num_slots=1)
    model = VLearning("ValueNetPolicy", env, init_cases=0, gradient_steps=4)
    with pytest.raises(ValueError, match="bad_fraction: got 3"):
        model.update_settings(gradient_steps=7, bad_fraction=3)
    assert model.gradient_steps == 4
    with pytest.raises(ValueError, match="setting 'gamma'; allowed: cases_per_episode"):
        model.update_settings(gamma=0.5)
    model.update_settings(gradient_steps=7, n_step=None)
    assert model.gradient_steps == 7 and model.n_step is None


@pytest.mark.parametrize("verbose", [0, 1])
def test_learning_without_a_log_folder_leaves_nothing_in_the_temp_dir(
    tmp_path, monkeypatch, capsys, verbose
):
    import tempfile

    # SB3's own default makes an empty SB3-<date> folder in the temp dir per learn.
    monkeypatch.delenv("SB3_LOGDIR", raising=False)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    model = tiny_model(brisk_env(time_limit=8.0), verbose=verbose)
    model.learn(2)
    model.learn(1, reset_num_timesteps=False)
    assert list(tmp_path.glob("SB3-*")) == []
    printed = capsys.readouterr().out
    # The episode table SB3 prints at verbose 1, twice per learn of 2 episodes.
    assert printed.count("exploration_rate") == 3 * verbose
    # Once a tensorboard folder is set, it logs there as SB3 would.
    model.tensorboard_log = str(tmp_path / "tb")
    model.learn(1, reset_num_timesteps=False)
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))
    assert list(tmp_path.glob("SB3-*")) == []


def test_a_logger_set_by_the_user_is_kept(tmp_path):
    from stable_baselines3.common.logger import configure

    model = tiny_model(brisk_env(time_limit=8.0))
    mine = configure(str(tmp_path / "mine"), ["csv"])
    model.set_logger(mine)
    model.learn(2)
    assert model.logger is mine
    rows = (tmp_path / "mine" / "progress.csv").read_text().splitlines()
    assert "train/loss" in rows[0] and len(rows) == 3


@pytest.mark.slow
def test_the_optimizer_follows_the_learning_rate_schedule_and_a_rate_set_at_load(tmp_path):
    env = brisk_env(norm="right", time_limit=12.0)
    model = tiny_model(env, learning_rate=lambda progress: 1e-3 * progress)  # 1e-3 to 0
    model.learn(4)
    # At the last episode 1/4 of the run remains: the schedule's rate then.
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(2.5e-4)
    model.save(tmp_path / "m.zip")
    again = VLearning.load(tmp_path / "m.zip", env=env, learning_rate=1e-5)
    again.learn(1, reset_num_timesteps=False)
    assert again.policy.optimizer.param_groups[0]["lr"] == pytest.approx(1e-5)


# -- resuming: a saved model holds all the state its training goes on from ----------
def _equal_state(a, b) -> bool:
    """Nested state dicts (tensors, arrays, numbers, lists) equal bit for bit."""
    if isinstance(a, torch.Tensor) or isinstance(b, torch.Tensor):
        return (
            isinstance(a, torch.Tensor)
            and isinstance(b, torch.Tensor)
            and a.dtype == b.dtype
            and a.shape == b.shape
            and torch.equal(a, b)
        )
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return np.array_equal(a, b) and np.asarray(a).dtype == np.asarray(b).dtype
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_equal_state(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(_equal_state(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def _training_state(model) -> dict:
    """Everything the rest of a run depends on (and its curve), comparable."""
    import json

    return {
        "policy": model.policy.state_dict(),  # V and the target network V'
        "optimizer": model.policy.optimizer.state_dict(),
        "training_state": model.training_state.state_dict(),  # generator, E, E_b, hold-out
        "counters": [model.num_timesteps, model._episode_num, model.exploration_rate],
        "progress": model._current_progress_remaining,
        # NaN shares (none of a kind seen) compare equal as JSON text.
        "curve": json.dumps(model.eval_history),
        "init_loss": model.init_validation_loss,
    }


RESUME_SETTINGS = {"cases_per_episode": 2, "gradient_steps": 2, "eval_interval": 2}


def test_a_run_stopped_saved_loaded_and_continued_ends_as_the_run_never_stopped(tmp_path):
    """Stopped after episode 2 of 4 (as a killed run's last checkpoint), saved, loaded
    and continued to the same total, a run ends bit for bit as the one never stopped:
    V, V', the optimizer, Algorithm 1's generator, E, E_b and the validation curve."""
    from stable_baselines3.common.callbacks import BaseCallback

    def env():
        return brisk_env(norm="right", time_limit=12.0)

    whole = tiny_model(env(), **RESUME_SETTINGS).learn(4)
    assert [e["episode"] for e in whole.eval_history] == [2, 4]

    class StopAfterTwo(BaseCallback):
        def _on_step(self) -> bool:
            return self.model.num_timesteps < 2

    stopped = tiny_model(env(), **RESUME_SETTINGS).learn(4, callback=StopAfterTwo())
    # The callback comes after the episode's validation and V' <- V.
    assert stopped.num_timesteps == 2 and [e["episode"] for e in stopped.eval_history] == [2]
    stopped.save(tmp_path / "m.zip")
    loaded = VLearning.load(tmp_path / "m.zip", env=env())
    assert _equal_state(_training_state(loaded), _training_state(stopped))
    loaded.learn(2, reset_num_timesteps=False)
    assert _equal_state(_training_state(loaded), _training_state(whole))


def test_an_episode_whose_every_trajectory_collides_trains_on_e_b_alone():
    """With no line 1 (init_cases=0) E starts empty; in a 3 m area, with every action
    random, both trajectories of the first episode collide, so E stays empty and only
    E_b has pairs: the episode's gradient steps draw their whole batch from E_b."""
    env = small_env(area_size=3.0, min_travel=2.0, time_limit=6.0)
    model = tiny_model(env, init_cases=0, num_validation_cases=0, exploration_initial_eps=1.0)
    before = {k: v.clone() for k, v in model.policy.value_net.state_dict().items()}
    model.learn(1)
    assert len(model.experience) == 0 and len(model.bad_experience) > 0
    after = model.policy.value_net.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


def test_a_zip_saved_without_training_state_loads_with_a_warning_naming_what_it_lacks(
    tmp_path, monkeypatch
):
    """Model zips saved before the training state was kept still load (weights,
    optimizer, counters), with a warning that continuing from them does not reproduce
    the run; a later version of the state than this code reads is refused by name."""
    import zipfile

    from agents.sb3 import vlearning

    env = brisk_env(norm="right", time_limit=12.0)
    model = tiny_model(env)
    model.learn(1)
    model.save(tmp_path / "new.zip")
    with (
        zipfile.ZipFile(tmp_path / "new.zip") as src,
        zipfile.ZipFile(tmp_path / "old.zip", "w") as dst,
    ):
        assert "training_state.pth" in src.namelist()
        for info in src.infolist():
            if info.filename != "training_state.pth":
                dst.writestr(info, src.read(info))
    with pytest.warns(vlearning.IncompleteCheckpointWarning) as caught:
        old = VLearning.load(tmp_path / "old.zip", env=env)
    message = str(caught[0].message)
    assert str(tmp_path / "old.zip") in message
    assert "experience sets E and E_b" in message and "generator" in message
    assert _equal_state(old.policy.state_dict(), model.policy.state_dict())
    assert old.num_timesteps == 1 and len(old.experience) == 0  # as the warning says
    old.learn(1, reset_num_timesteps=False)  # and it trains on

    monkeypatch.setattr(vlearning, "TRAINING_STATE_VERSION", 99)
    model.save(tmp_path / "future.zip")
    monkeypatch.undo()
    with pytest.raises(ValueError, match=r"future.zip holds training state version 99; this"):
        VLearning.load(tmp_path / "future.zip", env=env)


def test_a_callback_that_stops_learning_still_gets_the_episodes_records_written():
    import io

    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import HumanOutputFormat, Logger

    class StopNow(BaseCallback):
        def _on_step(self) -> bool:
            return False

    model = tiny_model(brisk_env())
    out = io.StringIO()
    model.set_logger(Logger(None, [HumanOutputFormat(out)]))
    model.learn(5, callback=StopNow(), log_interval=100)
    assert model.num_timesteps == 1 and "loss" in out.getvalue()


SQUARE = [[(1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)]]
OPEN_SPACE = (
    r"V-learning trains in open space, because the value network sees no static obstacles; "
    r"allowed: scenario 'random' \| 'passing' \| .* with obstacles=\(\)"
)


@pytest.mark.parametrize(
    ("make", "found"),
    [
        (lambda: "CrowdNavObstacles-v0", "scenario 'pillars'"),  # an id, made by SB3
        (lambda: gym.make("CrowdNavObstacles-v0"), "scenario 'pillars'"),
        (lambda: small_env(scenario="corridor"), "scenario 'corridor'"),
        (lambda: small_env(scenario="doorway"), "scenario 'doorway'"),
        (lambda: small_env(obstacles=SQUARE), r"obstacles \(1 polygon\)"),
        (
            lambda: DummyVecEnv([lambda: small_env(scenario="pillars", obstacles=SQUARE * 2)]),
            r"scenario 'pillars' and obstacles \(2 polygons\)",
        ),
    ],
)
def test_vlearning_refuses_an_env_with_static_obstacles(make, found):
    """Algorithm 1's training and validation cases are open space whatever the config:
    it would train without a wall in sight while the config said otherwise."""
    with pytest.raises(ValueError, match=f"^VLearning: the env's config has {found}; {OPEN_SPACE}"):
        VLearning("ValueNetPolicy", make())


def test_load_and_set_env_refuse_an_env_with_static_obstacles(tmp_path):
    model = tiny_model(small_env())
    model.save(tmp_path / "m.zip")
    with pytest.raises(ValueError, match=f"^VLearning.load: .*scenario 'pillars'; {OPEN_SPACE}"):
        VLearning.load(tmp_path / "m.zip", env=small_env(scenario="pillars"))
    with pytest.raises(ValueError, match=f"^VLearning.set_env: .*obstacles .*; {OPEN_SPACE}"):
        model.set_env(small_env(obstacles=SQUARE))
    # Open-space scenarios other than the random one are still taken.
    VLearning.load(tmp_path / "m.zip", env=small_env(scenario="crossing"))
    # A model without an env takes the config it was saved with, and checks it too.
    bare = VLearning.load(tmp_path / "m.zip")
    bare.env_config = {**bare.env_config, "scenario": "pillars"}
    with pytest.raises(ValueError, match=f"^VLearning: .*scenario 'pillars'; {OPEN_SPACE}"):
        bare._env_config()
