"""Known answers for what a VLearning model holds and restores (its training state: E,
E_b, the generator, the counters, ``max_agents``) and for what one episode of
Algorithm 1 logs. Experience sets are filled by hand with pairs whose value is their
index, so where each pair must lie after a save, a load or a resize is worked out by
hand."""

from __future__ import annotations

import json
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
import torch
from stable_baselines3.common.logger import KVWriter, Logger

from agents.rollout import Rollout, simulate
from agents.sb3 import VLearning
from agents.sb3.experience import ExperienceSet
from crowdnav_gym import scenarios
from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.crowd import NonCooperative


def _env(num_agents: int = 2) -> gym.Env:
    """Short, brisk open-space scenes of ``num_agents`` agents and one slot."""
    return gym.make(
        "CrowdNav-v0",
        num_agents=num_agents,
        num_slots=1,
        area_size=6.0,
        min_travel=3.0,
        v_pref_range=(0.8, 1.2),
        time_limit=4.0,
    )


def _model(env: gym.Env | None = None, **settings: Any) -> VLearning:
    """The smallest VLearning: no line 1 (init_cases 0, so E and E_b hold only what a
    test puts there), no validation, one case and one gradient step per episode."""
    smallest: dict[str, Any] = {
        "init_cases": 0,
        "num_validation_cases": 0,
        "cases_per_episode": 1,
        "gradient_steps": 1,
        "batch_size": 8,
        "eval_interval": 100,
    }
    model = VLearning("ValueNetPolicy", env or _env(), seed=0, **{**smallest, **settings})
    model.set_logger(Logger(None, []))  # steps called outside learn record somewhere
    return model


def _fill(e: ExperienceSet, values: list[float]) -> None:
    """Add pairs whose every state feature and value is the given number, in order."""
    v = np.asarray(values, dtype=np.float32)
    e.add(np.repeat(v[:, None], e.states.shape[1], axis=1), v)


def _held(e: ExperienceSet) -> list[float]:
    """The values E holds, slot by slot (its filled part), checking each pair's state
    still carries its value (pairs moved whole)."""
    n = len(e)
    assert (e.states[:n] == e.values[:n, None]).all()
    return e.values[:n].tolist()


# -- E and E_b through save and load ---------------------------------------------------
@pytest.fixture(scope="module")
def wrapped_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A model whose E (room for 5) took pairs 0 .. 6, so it wrapped: slots hold
    [5, 6, 2, 3, 4] and pair 2, the oldest, is the next replaced (slot 2); E_b (room for
    4) took 10, 11: slots [10, 11], next slot 2. Saved to a zip."""
    model = _model(experience_size=5, bad_experience_size=4)
    _fill(model.experience, [0, 1, 2, 3, 4, 5, 6])
    _fill(model.bad_experience, [10, 11])
    assert _held(model.experience) == [5, 6, 2, 3, 4]
    path = tmp_path_factory.mktemp("state") / "wrapped.zip"
    model.save(path)
    return path


def test_a_loaded_e_keeps_its_slots_and_replaces_the_same_oldest_pair_next(
    wrapped_zip: Path,
) -> None:
    """Loaded at the capacity it was saved with, E lies as it lay, so the next pair (7)
    replaces pair 2 in slot 2, as it would have in the saved model; E_b's next pair
    goes after its two."""
    model = VLearning.load(wrapped_zip, env=_env())
    e, bad = model.experience, model.bad_experience
    assert _held(e) == [5, 6, 2, 3, 4] and e._next == 2
    _fill(e, [7])
    assert _held(e) == [5, 6, 7, 3, 4]
    assert _held(bad) == [10, 11]
    _fill(bad, [12])
    assert _held(bad) == [10, 11, 12]


def test_set_env_after_a_load_without_env_keeps_the_training_state(wrapped_zip: Path) -> None:
    """A model loaded without an env has its E, E_b and generator from the zip; giving it
    the env to train in changes the env only."""
    model = VLearning.load(wrapped_zip)
    rng = model.rng.bit_generator.state
    model.set_env(_env())
    assert _held(model.experience) == [5, 6, 2, 3, 4] and _held(model.bad_experience) == [10, 11]
    assert model.rng.bit_generator.state == rng


# -- what an episode logs and counts -----------------------------------------------------
class _Records(KVWriter):
    """Every dump's records, with the sizes of E and E_b at that moment."""

    def __init__(self, model: VLearning) -> None:
        self.model = model
        self.dumps: list[dict[str, Any]] = []

    def write(self, key_values: dict[str, Any], key_excluded: Any, step: int = 0) -> None:
        sizes = {"E": len(self.model.experience), "E_b": len(self.model.bad_experience)}
        self.dumps.append({**key_values, **sizes})


def test_each_episode_counts_once_and_logs_its_number_and_the_sizes_of_e_and_e_b() -> None:
    """Three episodes: the episode counter and time/episodes go 1, 2, 3; train/experience
    and train/bad_experience are |E| and |E_b| after that episode's assimilation, and
    E, empty before (no line 1), grows."""
    model = _model()
    records = _Records(model)
    model.set_logger(Logger(None, [records]))
    model.learn(3)
    assert model._episode_num == 3 and model.num_timesteps == 3
    assert [d["time/episodes"] for d in records.dumps] == [1, 2, 3]
    assert [d["train/experience"] for d in records.dumps] == [d["E"] for d in records.dumps]
    assert [d["train/bad_experience"] for d in records.dumps] == [d["E_b"] for d in records.dumps]
    assert 0 < records.dumps[0]["E"] < records.dumps[-1]["E"]


def _straight(case: scenarios.Case, cfg: CrowdNavConfig) -> Rollout:
    return simulate(case, NonCooperative(), cfg, record_states=True)


def test_an_episode_succeeds_when_every_agent_arrives_and_collides_when_any_agent_does() -> None:
    """rollout/success_rate and rollout/collision_rate as Table 1 counts cases: success
    when every agent arrived, collision when any collided. Three cases walked straight
    (5 s limit): agents 0 and 1 head-on while agent 2 walks 1 m clear of them (a
    collision, not a success); agent 0 walks 1 m, agent 1 is 20 m from its goal (neither);
    two agents 1 m apart, each walking 1 m (a success). So 1/3 and 1/3."""
    cfg = CrowdNavConfig(num_agents=3, num_slots=1, time_limit=5.0)
    crash = scenarios.Case(
        [[0.0, 0.0], [4.0, 0.0], [0.0, 5.0]],
        [[4.0, 0.0], [0.0, 0.0], [1.0, 5.0]],
        [0.3, 0.3, 0.3],
        [1.0, 1.0, 1.0],
    )
    partial = scenarios.Case(
        [[0.0, 0.0], [0.0, 3.0]], [[1.0, 0.0], [20.0, 3.0]], [0.3, 0.3], [1.0, 1.0]
    )
    clean = scenarios.Case(
        [[0.0, 0.0], [0.0, 3.0]], [[1.0, 0.0], [1.0, 3.0]], [0.3, 0.3], [1.0, 1.0]
    )
    rollouts = [_straight(c, cfg) for c in (crash, partial, clean)]
    crashed = rollouts[0].trajectory
    assert crashed.collided[:2].all() and crashed.reached[2] and not crashed.collided[2]
    assert rollouts[1].trajectory.reached.tolist() == [True, False]
    model = _model()
    records = _Records(model)
    model.set_logger(Logger(None, [records]))
    model._record_rollouts(rollouts, 0.0)
    model.logger.dump()
    assert records.dumps[0]["rollout/success_rate"] == pytest.approx(1 / 3)
    assert records.dumps[0]["rollout/collision_rate"] == pytest.approx(1 / 3)


def test_the_loss_of_an_episode_is_the_mean_of_its_gradient_steps_losses() -> None:
    """train/loss: three gradient steps whose fits return 1, 2 and 6 give 3."""
    model = _model(gradient_steps=3)
    _fill(model.experience, [0.0] * 10)
    losses = iter([1.0, 2.0, 6.0])
    model._fit = lambda s, v: next(losses)  # type: ignore[method-assign]
    assert model._train_step() == 3.0


# -- line 2 and the fitting schedule ----------------------------------------------------------
def test_without_line_1_the_target_network_still_starts_as_v() -> None:
    """Line 2 (V' <- V) comes after line 1 even when line 1 fits nothing (init_cases 0):
    a V set before learning (here: every weight 0, output bias 0.5) is V' too."""
    model = _model()
    with torch.no_grad():
        for p in model.policy.value_net.parameters():
            p.zero_()
        model.policy.value_net.head[-1].bias.fill_(0.5)
    model.initialise()
    target = model.policy.value_net_target.state_dict()
    assert all(torch.equal(v, target[k]) for k, v in model.policy.value_net.state_dict().items())


# -- max_agents through save and load --------------------------------------------------
@pytest.fixture(scope="module")
def old_zip(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A model of a 3-agent env made with max_agents 2, as a zip of before
    ``max_agents_setting`` was saved beside the count (its data without the key)."""
    folder = tmp_path_factory.mktemp("agents")
    _model(_env(3), max_agents=2).save(folder / "two.zip")
    with (
        zipfile.ZipFile(folder / "two.zip") as src,
        zipfile.ZipFile(folder / "old.zip", "w") as dst,
    ):
        for info in src.infolist():
            body = src.read(info)
            if info.filename == "data":
                data = json.loads(body)
                del data["max_agents_setting"]
                body = json.dumps(data).encode()
            dst.writestr(info, body)
    return folder / "old.zip"


def test_a_zip_of_before_max_agents_setting_keeps_its_saved_count(old_zip: Path) -> None:
    """Saved before the setting was kept apart from its count, a zip's max_agents (2)
    is what it was trained with, not the 3-agent env's count."""
    model = VLearning.load(old_zip, env=_env(3))
    assert model.max_agents == 2 and model.max_agents_setting == 2


# -- parameters without the training state ----------------------------------------------
def test_parameters_without_the_training_state_warn_once_and_keep_e(wrapped_zip: Path) -> None:
    """set_parameters of V, V' and the optimizer alone (as a zip of before the training
    state gives them) says, once, that the generator and E were not in them, and leaves
    the model's own E alone; loading such a zip says so once too (from load itself)."""
    from agents.sb3.vlearning import IncompleteCheckpointWarning

    model = VLearning.load(wrapped_zip, env=_env())
    params = model.get_parameters()
    del params["training_state"]
    with pytest.warns(IncompleteCheckpointWarning) as caught:
        model.set_parameters(params)
    said = [str(w.message) for w in caught if w.category is IncompleteCheckpointWarning]
    assert len(said) == 1 and "set_parameters" in said[0]
    assert _held(model.experience) == [5, 6, 2, 3, 4]

    old = wrapped_zip.with_name("old_format.zip")
    with zipfile.ZipFile(wrapped_zip) as src, zipfile.ZipFile(old, "w") as dst:
        for info in src.infolist():
            if info.filename != "training_state.pth":
                dst.writestr(info, src.read(info))
    with pytest.warns(IncompleteCheckpointWarning) as caught:
        VLearning.load(old, env=_env())
    said = [str(w.message) for w in caught if w.category is IncompleteCheckpointWarning]
    assert len(said) == 1 and str(old) in said[0]


# -- a bad training state is refused before anything is set ------------------------------
def _bad_training_state(state: dict[str, Any], case: str, dim: int) -> dict[str, Any]:
    """``state`` with one part broken as a hand-edited or corrupt zip could have it."""
    state = dict(state)
    if case == "more pairs than room":
        # Room for 5 holding 6: restoring it failed in numpy's broadcasting.
        state["experience"] = {
            "capacity": 5,
            "next": 0,
            "states": torch.zeros(6, dim),
            "values": torch.zeros(6),
        }
    elif case == "next slot out of room":
        state["experience"] = {**state["experience"], "next": 9}
    elif case == "hold-out of another width":
        # Taken as it was: the next validation_loss failed in torch's matmul.
        state["holdout"] = [torch.zeros(4, dim + 1), torch.zeros(4)]
    return state


@pytest.mark.parametrize(
    ("case", "named"),
    [
        ("more pairs than room", r"experience E \('experience'\) of 6 pairs"),
        ("next slot out of room", r"experience E \('experience'\) of 2 pairs .* next slot 9"),
        ("hold-out of another width", r"hold-out \('holdout'\) of shape"),
    ],
)
def test_a_training_state_that_does_not_fit_is_refused_before_any_part_is_set(
    case: str, named: str
) -> None:
    """set_parameters checks every part before SB3 sets them one by one: new weights
    beside a training state E cannot hold, or a hold-out V cannot read, are refused by
    name, and the model keeps its own weights (not those offered)."""
    model = _model(experience_size=5)
    _fill(model.experience, [1, 2])
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    params = _model(experience_size=5).get_parameters()
    params["policy"] = {k: v + 1.0 for k, v in params["policy"].items()}  # other weights
    dim = model.experience.states.shape[1]
    state = {**model.get_parameters()["training_state"]}
    state["holdout"] = [torch.zeros(4, dim), torch.zeros(4)]
    params["training_state"] = _bad_training_state(state, case, dim)
    with pytest.raises(ValueError, match=named):
        model.set_parameters(params)
    after = model.policy.state_dict()
    assert all(torch.equal(before[k], v) for k, v in after.items())
    assert _held(model.experience) == [1, 2]


def test_the_validation_set_is_the_canonical_cases_and_the_random_ones_with_reflections() -> None:
    """num_validation_cases 2 in a 2-agent world: passing, crossing, overtaking, then 2
    random cases and their 2 reflections in the x-axis (y negated): 7 cases."""
    cases = _model(num_validation_cases=2).validation
    assert len(cases) == 7
    assert [c.name for c in cases[:3]] == ["passing", "crossing", "overtaking"]
    for case, mirrored in zip(cases[3:5], cases[5:], strict=True):
        np.testing.assert_allclose(mirrored.start, case.start * [1.0, -1.0])


def test_each_episode_runs_m_training_cases() -> None:
    """Line 4: m = cases_per_episode = 3 random cases per episode, so two episodes make
    two greedy-or-not rollout calls of 3 cases each (no validation: C = 100)."""
    model = _model(cases_per_episode=3)
    sizes: list[int] = []
    rollouts = model._rollouts

    def spy(cases: list[scenarios.Case], epsilon: float) -> list[Rollout]:
        sizes.append(len(cases))
        return rollouts(cases, epsilon)

    model._rollouts = spy  # type: ignore[method-assign]
    model.learn(2)
    assert sizes == [3, 3]


def test_a_batch_takes_the_nearest_whole_number_of_pairs_of_e_b() -> None:
    """bad_fraction 0.2 of a batch of 8 is 1.6 pairs: 2 of E_b (labelled 1) and 6 of E
    (labelled 0), not 1 and 7."""
    model = _model(batch_size=8, bad_fraction=0.2)
    _fill(model.experience, [0.0] * 10)
    _fill(model.bad_experience, [1.0] * 10)
    batches: list[np.ndarray] = []
    model._fit = lambda s, v: batches.append(v.copy()) or 0.0  # type: ignore[method-assign]
    model._train_step()
    assert [b.tolist() for b in batches] == [[0.0] * 6 + [1.0] * 2]


def test_the_validation_curve_is_held_as_a_loaded_model_holds_it(tmp_path: Path) -> None:
    """eval_history is kept as JSON values (lists, None for NaN) as SB3 saves it, so the
    curve of a model in memory equals that of the same model saved and loaded."""
    model = _model(eval_interval=1)
    model.learn(1)
    assert len(model.eval_history) == 1
    model.save(tmp_path / "m.zip")
    loaded = VLearning.load(tmp_path / "m.zip", env=_env())
    assert loaded.eval_history == model.eval_history
    json.dumps(model.eval_history, allow_nan=False)  # strict JSON: no NaN, no numpy


def test_no_gradient_steps_fit_nothing() -> None:
    """gradient_steps 0: an episode assimilates its cases but V does not move."""
    model = _model(gradient_steps=0)
    before = {k: v.clone() for k, v in model.policy.value_net.state_dict().items()}
    fits: list[int] = []
    fit = model._fit
    model._fit = lambda s, v: fits.append(len(s)) or fit(s, v)  # type: ignore[method-assign]
    model.learn(1)
    assert fits == [] and len(model.experience) > 0
    after = model.policy.value_net.state_dict()
    assert all(torch.equal(before[k], v) for k, v in after.items())


def test_a_second_learn_restarts_the_exploration_schedule_at_its_first_episode() -> None:
    """epsilon 0.9 -> 0.1 over the first half of each learn of 4 episodes: 0.9, 0.5, 0.1,
    0.1 (progress 0, 1/4, 1/2, 3/4). A second learn(4) (reset_num_timesteps, the
    default, counts from 0 again) goes the same way; its first episode explored at the
    0.1 the first learn ended with (the progress left from it) before the fix."""
    model = _model(exploration_initial_eps=0.9, exploration_final_eps=0.1)
    seen: list[float] = []
    rollouts = model._rollouts

    def spy(cases: list[scenarios.Case], epsilon: float) -> list[Rollout]:
        seen.append(epsilon)
        return rollouts(cases, epsilon)

    model._rollouts = spy  # type: ignore[method-assign]
    model.learn(4)
    model.learn(4)
    assert seen == pytest.approx([0.9, 0.5, 0.1, 0.1] * 2)
