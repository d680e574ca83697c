"""Bad inputs to the recently added surfaces that an audit found crashing deep inside
(or silently taken): the training phases a checkpoint and its record carry, resuming
with fewer episodes, unwritable output folders, the replay's phase episodes,
``VLearning.load``'s and ``set_parameters``' arguments and the weight files' tensors.

Each must raise a ValueError or TypeError (``SettingsError`` for a training run) that
names what was wrong and what is allowed, before anything is changed.
"""

from __future__ import annotations

import copy
import json
import os
import runpy
import shutil
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
import torch

import agents
import crowdnav_gym  # noqa: F401  (registers CrowdNav-v0)
from agents.sb3 import VLearning
from agents.training import SettingsError, train
from tests.agents.test_training import SMALL_ENV, TINY  # the training tests' tiny run

ROOT = Path(__file__).resolve().parents[2]
RUN = {"norm": "right", "agents": 2, "algo_kwargs": TINY, "env_kwargs": SMALL_ENV}


@pytest.fixture(scope="module")
def one_episode(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The files of a one-episode run (weights, record, checkpoint), made once."""
    out = tmp_path_factory.mktemp("run") / "net.pt"
    argv = sys.argv
    sys.argv = ["train_sa_cadrl.py", "--episodes", "1"]
    try:
        train(out, episodes=1, **RUN)
    finally:
        sys.argv = argv
    return out


@pytest.fixture
def run_copy(one_episode: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A copy of the one-episode run's files to resume from, as its command would."""
    for suffix in (".pt", ".json", ".zip"):
        shutil.copy(one_episode.with_suffix(suffix), tmp_path / f"net{suffix}")
    monkeypatch.setattr("sys.argv", ["train_sa_cadrl.py", "--episodes", "2"])
    return tmp_path / "net.pt"


def _edit_checkpoint_data(ckpt: Path, edit: Any) -> None:
    """Rewrite the SB3 ``data`` member of ``ckpt`` with ``edit(data)`` applied."""
    tmp = ckpt.with_name("edited.zip")
    with zipfile.ZipFile(ckpt) as a, zipfile.ZipFile(tmp, "w") as b:
        for name in a.namelist():
            member = a.read(name)
            if name == "data":
                data = json.loads(member)
                edit(data)
                member = json.dumps(data).encode()
            b.writestr(name, member)
    os.replace(tmp, ckpt)


# -- 1. the training phases a checkpoint carries -------------------------------------

BAD_KEPT_PHASES = [
    ("oops", "training_phases: 'oops', not a list"),
    (5, "training_phases: 5, not a list"),
    ([1, 2], "phase 0 is 1, not an object"),
    (["ab"], "phase 0 is 'ab', not an object"),
    ([{"command": "x"}], "phase 0 has episodes None"),
    ([{"episodes": [0]}], "phase 0 has episodes [0]"),
    ([{"episodes": [-5, 1]}], "phase 0 has episodes [-5, 1] after episode 0"),
    ([{"episodes": [0, 1.5]}], "phase 0 has episodes [0, 1.5]"),
    ([{"episodes": [0, 7]}], "the phases end at episode 7, the checkpoint at 1"),
    ([{"episodes": [0, None], "command": "c", "seconds": "abc"}], "phase 0 has seconds 'abc'"),
]


@pytest.mark.parametrize(("phases", "named"), BAD_KEPT_PHASES)
def test_a_checkpoint_with_bad_training_phases_is_refused_naming_them(
    run_copy: Path, phases: Any, named: str
) -> None:
    ckpt = run_copy.with_suffix(".zip")
    _edit_checkpoint_data(ckpt, lambda data: data.__setitem__("training_phases", phases))
    weights = run_copy.read_bytes()
    with pytest.raises(SettingsError) as info:
        train(run_copy, episodes=2, **RUN)
    message = str(info.value)
    assert message.startswith(f"checkpoint {ckpt}: training_phases")
    assert named in message and "allowed: a list of phases" in message
    assert f"delete {ckpt}" in message
    assert run_copy.read_bytes() == weights  # refused before any training


def test_a_checkpoint_without_training_phases_takes_them_from_its_record(run_copy: Path) -> None:
    _edit_checkpoint_data(run_copy.with_suffix(".zip"), lambda d: d.pop("training_phases"))
    record = train(run_copy, episodes=2, **RUN)
    assert [p["episodes"] for p in record["phases"]] == [[0, 1], [1, 2]]
    assert record["phases"][0]["command"] == "train_sa_cadrl.py --episodes 1"


# -- the record beside a checkpoint that kept no phases --------------------------------


def _with_record(out: Path, edit: Any) -> None:
    _edit_checkpoint_data(out.with_suffix(".zip"), lambda d: d.__setitem__("training_phases", []))
    path = out.with_suffix(".json")
    record = json.loads(path.read_text())
    edit(record)
    path.write_text(json.dumps(record))


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (lambda r: r.__setitem__("phases", "abc"), "phases: 'abc', not a list"),
        (lambda r: r.__setitem__("phases", [1]), "phase 0 is 1, not an object"),
        (lambda r: r.__setitem__("phases", [{"command": "x"}]), "phase 0 has episodes None"),
        (lambda r: r.__setitem__("phases", [{"episodes": [-3, 1]}]), "episodes [-3, 1]"),
        (lambda r: r.__setitem__("phases", []), "no phase for its 1 episodes"),
        (
            lambda r: (r.pop("phases"), r.__setitem__("resumed_at_episode", 7)),
            "resumed_at_episode 7; allowed: a whole number in [0, 1]",
        ),
    ],
)
def test_a_record_with_bad_phases_is_refused_naming_it(
    run_copy: Path, edit: Any, named: str
) -> None:
    _with_record(run_copy, edit)
    with pytest.raises(SettingsError) as info:
        train(run_copy, episodes=2, **RUN)
    message = str(info.value)
    assert message.startswith(f"record {run_copy.with_suffix('.json')}")
    assert named in message and "correct or delete" in message


def test_an_unreadable_record_leaves_the_earlier_episodes_unrecorded(run_copy: Path) -> None:
    """As documented: a record that cannot be read (here truncated) holds no history."""
    _edit_checkpoint_data(
        run_copy.with_suffix(".zip"), lambda d: d.__setitem__("training_phases", [])
    )
    path = run_copy.with_suffix(".json")
    path.write_text(path.read_text()[:100])
    record = train(run_copy, episodes=2, **RUN)
    assert [(p["episodes"], p["command"]) for p in record["phases"]][0] == ([0, 1], None)


# -- resuming with fewer episodes, unwritable folders ----------------------------------


def test_resuming_with_fewer_episodes_than_the_checkpoint_is_refused(run_copy: Path) -> None:
    record_before = run_copy.with_suffix(".json").read_text()
    with pytest.raises(
        SettingsError, match=r"train episodes: got 0, but checkpoint .* has trained 1"
    ):
        train(run_copy, episodes=0, **RUN)
    assert run_copy.with_suffix(".json").read_text() == record_before
    # As many as it has rewrites its files as they are.
    assert train(run_copy, episodes=1, **RUN)["episodes"] == 1


def _unwritable_folder() -> Path:
    """A folder in which no file can be made, even by root: /proc, where there is one."""
    proc = Path("/proc")
    try:
        with tempfile.TemporaryFile(dir=proc):
            pass
    except OSError:
        return proc
    pytest.skip("no folder here that refuses new files")


@pytest.mark.parametrize("where", ["out", "tensorboard_log"])
def test_an_output_folder_that_cannot_be_written_is_refused_before_training(
    where: str, tmp_path: Path
) -> None:
    folder = _unwritable_folder() / "crowdnav-audit"
    kwargs: dict[str, Any] = {"episodes": 1, "checkpoint_every": 0, **RUN}
    out = folder / "net.pt" if where == "out" else tmp_path / "net.pt"
    if where == "tensorboard_log":
        kwargs["tensorboard_log"] = str(folder / "tb")
    with pytest.raises(SettingsError, match=rf"train {where}: got .*cannot be written.*allowed"):
        train(out, **kwargs)
    assert not (tmp_path / "net.zip").exists()


# -- 2. retrain_shipped: a phase's episodes --------------------------------------------

TINY_COMMAND = (
    "train_sa_cadrl.py --norm right --agents 2 --seed 3 --init-cases 3 --cases-per-episode 1"
    " --gradient-steps 2 --eval-interval 100 --out /elsewhere/net.pt --episodes {n}"
)


@pytest.mark.parametrize(
    "episodes",
    [[0.7, 2.9], ["0", "2"], [False, True], [0, 0], [2, 1]],
    ids=["floats", "strings", "bools", "empty", "backwards"],
)
def test_a_replayed_phase_needs_whole_increasing_episodes(episodes: list[Any]) -> None:
    plan = runpy.run_path(str(ROOT / "examples/retrain_shipped.py"))["plan"]
    last = 2 if episodes != [2, 1] else 1
    phases = [{"episodes": episodes, "command": TINY_COMMAND.format(n=last)}]
    if episodes == [2, 1]:
        phases.insert(0, {"episodes": [0, 2], "command": TINY_COMMAND.format(n=2)})
    record = {"command": TINY_COMMAND.format(n=last), "phases": phases}
    with pytest.raises(ValueError, match=r"episodes .*; allowed: \[first, last\], two whole"):
        plan(record, Path("/tmp/x.pt"))


# -- 3. VLearning.load and set_parameters ----------------------------------------------


def _env() -> gym.Env:
    return gym.make("CrowdNav-v0", num_agents=2, num_slots=1, norm="right", **SMALL_ENV)


def test_load_refuses_an_unknown_setting(one_episode: Path) -> None:
    with pytest.raises(
        ValueError, match=r"VLearning.load: unknown setting\(s\) 'batchsize'; allowed"
    ):
        VLearning.load(one_episode.with_suffix(".zip"), env=_env(), batchsize=64)
    # A setting the model saves still loads.
    model = VLearning.load(one_episode.with_suffix(".zip"), env=_env(), batch_size=64)
    assert model.batch_size == 64


def test_the_constructor_refuses_policy_kwargs_that_are_not_a_dict() -> None:
    with pytest.raises(ValueError, match="VLearning policy_kwargs: got list"):
        VLearning("ValueNetPolicy", _env(), policy_kwargs=[("network", "cadrl")])  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("policy_kwargs", "named"),
    [
        ({"horizon": "x"}, "lookahead horizon 'x'; allowed: (0, 10] s"),
        ({"horizon": True}, "lookahead horizon True; allowed"),
        ({"net_kwargs": "x"}, "net_kwargs: got str 'x'; allowed: None or a dict"),
        ({"net_kwargs": {"num_slots": 2}}, "'num_slots' (the slots are the env's"),
        ({"net_kwargs": {"hiden": [3]}}, "net_kwargs: 'hiden'; allowed: block_units, hidden"),
        ({"net_kwargs": {"hidden": "x"}}, "SymmetricValueNet hidden: got 'x'; allowed"),
        ({"net_kwargs": {"hidden": [2.5]}}, "hidden: got [2.5]; allowed: layer widths"),
        ({"net_kwargs": {"block_units": "a"}}, "block_units: got 'a'; allowed: a whole"),
        ({"network": "cadrl", "net_kwargs": {"hidden": [None]}}, "CADRLValueNet hidden"),
    ],
)
def test_the_constructor_names_a_bad_policy_setting(
    policy_kwargs: dict[str, Any], named: str
) -> None:
    """Each failed in int(), a comparison or a call with Python's own words."""
    with pytest.raises(ValueError) as info:
        VLearning("ValueNetPolicy", _env(), policy_kwargs=policy_kwargs)
    assert named in str(info.value)


def test_a_value_network_takes_whole_numbers_only() -> None:
    """int() took 2.7 slots as 2 and 1.5 units wide as 1, silently."""
    from agents.networks import CADRLValueNet, SymmetricValueNet

    with pytest.raises(ValueError, match=r"SymmetricValueNet num_slots: got 2.7; allowed"):
        SymmetricValueNet(num_slots=2.7)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"CADRLValueNet hidden: got \[1.5\]; allowed"):
        CADRLValueNet(hidden=(1.5,))  # type: ignore[arg-type]
    assert SymmetricValueNet(num_slots=2, hidden=[20]).hidden == [20]


def _bad_parameters(params: dict[str, Any], case: str) -> dict[str, Any]:
    params = copy.deepcopy(params)
    key = next(iter(params["policy"]))
    if case == "shape":
        params["policy"][key] = torch.zeros(3, 3)
    elif case == "nan":
        params["policy"][key] = params["policy"][key] * float("nan")
    elif case == "not a tensor":
        params["policy"][key] = [1.0, 2.0]
    elif case == "policy not a dict":
        params["policy"] = 5
    elif case == "unknown name":
        params["policy"]["zzz"] = torch.zeros(1)
    elif case == "optimizer":
        params["policy.optimizer"] = {"state": {}}
    elif case == "training state":
        params["training_state"] = {**params["training_state"], "rng": 1}
    return params


@pytest.mark.parametrize(
    ("case", "named"),
    [
        ("shape", r"policy value_net\.\S+ is \(3, 3\); the model's is a tensor of shape"),
        ("nan", r"holds NaN or inf; allowed: finite weights"),
        ("not a tensor", r"is list; the model's is a tensor of shape"),
        ("policy not a dict", r"policy is int, not a state dict"),
        ("unknown name", r"policy state dict: unknown zzz"),
        ("optimizer", r"policy.optimizer is not this model's optimizer state"),
        ("training state", r"generator \('rng'\) cannot be restored"),
    ],
)
def test_set_parameters_refuses_bad_parameters_before_setting_any(
    one_episode: Path, case: str, named: str
) -> None:
    model = VLearning.load(one_episode.with_suffix(".zip"), env=_env())
    before = copy.deepcopy(model.get_parameters())
    with pytest.raises(ValueError, match=named):
        model.set_parameters(_bad_parameters(before, case))
    after = model.get_parameters()
    assert all(torch.equal(before["policy"][k], v) for k, v in after["policy"].items())
    assert after["policy.optimizer"]["param_groups"] == before["policy.optimizer"]["param_groups"]


def test_set_parameters_names_a_missing_file_as_given(one_episode: Path, tmp_path: Path) -> None:
    model = VLearning.load(one_episode.with_suffix(".zip"), env=_env())
    with pytest.raises(FileNotFoundError, match=r"set_parameters: no such file: .*nope\.zip$"):
        model.set_parameters(str(tmp_path / "nope.zip"))
    with pytest.raises(ValueError, match="set_parameters: .*net.json is not a model zip"):
        model.set_parameters(str(one_episode.with_suffix(".json")))


# -- 4. load_policy's weight files -----------------------------------------------------


def test_a_weight_file_with_non_finite_weights_is_refused(tmp_path: Path) -> None:
    """Its lookahead would score every action NaN, and act would return action 0."""
    data = torch.load(agents.weights_path("sa-cadrl-right"), weights_only=True)
    key = next(k for k, v in data["state_dict"].items() if v.is_floating_point())
    data["state_dict"][key] = data["state_dict"][key] * float("nan")
    path = tmp_path / "nan.pt"
    torch.save(data, path)
    with pytest.raises(ValueError, match=rf"nan.pt: state dict entry '{key}' holds NaN or inf"):
        agents.load_policy("sa-cadrl-right", weights=path)


def test_load_policy_refuses_weights_that_are_not_a_path() -> None:
    with pytest.raises(
        TypeError, match=r"load_policy\('sa-cadrl-right'\): weights: got int 5; allowed"
    ):
        agents.load_policy("sa-cadrl-right", weights=5)  # type: ignore[arg-type]
