"""A learning-rate schedule that gives no usable rate, and a run whose weights blow up,
are stopped with a message naming what happened and where, not left to torch's bare
"Invalid learning rate" or to NaN weights that every later episode acts on."""

import json
import math

import pytest
import torch

from agents.sb3 import TrainingDivergedError, ValueNetPolicy, VLearning
from agents.sb3.policies import schedule_rate
from tests.agents.test_training import SMALL_ENV, TINY, TRAIN_SCRIPT
from tests.agents.test_vlearning import brisk_env, tiny_model
from tests.script_modules import load_script

# SGD with heavy momentum at rate 1 blows the value network up within a few steps; the
# default RMSprop at the same rate does not.
EXPLODING = {"optimizer_class": torch.optim.SGD, "optimizer_kwargs": {"momentum": 0.99}}


def _finite(model):
    return all(bool(torch.isfinite(w).all()) for w in model.policy.value_net.parameters())


@pytest.mark.parametrize(
    ("schedule", "said"),
    [
        (lambda _: math.nan, "gives nan"),
        (lambda _: "fast", "gives 'fast'"),
        (lambda _: 2.0, "gives 2.0"),
        (lambda _: -1e-3, "gives -0.001"),
        (lambda _: 1 / 0, "raised ZeroDivisionError"),
    ],
)
def test_a_schedule_without_a_usable_rate_is_refused_when_the_model_is_built(schedule, said):
    with pytest.raises(ValueError, match="VLearning learning_rate") as err:
        VLearning("ValueNetPolicy", brisk_env(), learning_rate=schedule)
    assert said in str(err.value)
    assert "progress remaining 1" in str(err.value) and "[0, 1]" in str(err.value)


def test_the_policy_on_its_own_refuses_such_a_schedule_by_its_own_name():
    env = brisk_env()
    with pytest.raises(ValueError, match=r"ValueNetPolicy lr_schedule: the schedule gives nan"):
        ValueNetPolicy(
            env.observation_space,
            env.action_space,
            lr_schedule=lambda _: math.nan,
            config=env.unwrapped.config,
        )


def test_a_schedule_that_turns_bad_mid_run_stops_it_before_the_optimizer_takes_it():
    # Good while more than half the run remains, NaN after: the third of four episodes
    # reads it at progress remaining 0.5.
    def schedule(progress):
        return 1e-3 if progress > 0.5 else math.nan

    model = tiny_model(brisk_env(), learning_rate=schedule)
    with pytest.raises(ValueError, match=r"gives nan at progress remaining 0\.5;") as err:
        model.learn(4)
    assert "VLearning learning_rate" in str(err.value)
    assert model.num_timesteps == 2  # the two good episodes ran
    assert _finite(model)
    assert all(g["lr"] == 1e-3 for g in model.policy.optimizer.param_groups)


def test_a_schedule_that_ends_at_zero_as_sb3s_linear_ones_do_trains_to_the_end():
    model = tiny_model(brisk_env(), learning_rate=lambda p: 1e-3 * p)
    model.learn(2)
    assert model.num_timesteps == 2
    # The last episode's step read the rate at progress 1/2.
    assert model.policy.optimizer.param_groups[0]["lr"] == pytest.approx(5e-4)
    assert schedule_rate(lambda p: 1e-3 * p, 0.0, "x") == 0.0


def test_weights_that_blow_up_in_line_1_stop_the_run_there():
    model = tiny_model(
        brisk_env(), learning_rate=1.0, init_cases=10, init_epochs=5, policy_kwargs=EXPLODING
    )
    with pytest.raises(TrainingDivergedError) as err:
        model.learn(3)
    text = str(err.value)
    assert "diverged in line 1 (the regression on ORCA trajectories) at learning rate 1:" in text
    assert "the loss was inf" in text and "smaller learning_rate" in text
    assert model.num_timesteps == 0


class _PoisonsItsSecondStep(torch.optim.RMSprop):
    """RMSprop whose second step leaves a NaN weight, as a step that overflows would."""

    def step(self, closure=None):
        out = super().step(closure)
        self.steps = getattr(self, "steps", 0) + 1
        if self.steps == 2:
            with torch.no_grad():
                self.param_groups[0]["params"][0].view(-1)[0] = math.nan
        return out


def test_weights_left_nan_by_an_episodes_last_step_stop_the_run_in_that_episode():
    # Its loss was finite: the episode's weight check, not the next step's loss, says so.
    model = tiny_model(
        brisk_env(),
        init_cases=0,
        gradient_steps=2,
        policy_kwargs={"optimizer_class": _PoisonsItsSecondStep},
    )
    with pytest.raises(TrainingDivergedError) as err:
        model.learn(3)
    assert "diverged in episode 1 at learning rate 0.001: the value network's weights are " in str(
        err.value
    )
    assert model.num_timesteps == 0


def test_weights_that_blow_up_in_an_episode_name_that_episode():
    # No line 1: the first fit is episode 1's.
    model = tiny_model(
        brisk_env(), learning_rate=1.0, init_cases=0, gradient_steps=10, policy_kwargs=EXPLODING
    )
    with pytest.raises(TrainingDivergedError, match=r"diverged in episode \d+ at learning rate 1:"):
        model.learn(20)
    assert not _finite(model)
    assert model.num_timesteps < 20


def test_the_same_rate_with_the_default_optimizer_trains_on():
    # The check stops only what is not finite: RMSprop at rate 1 stays finite here.
    model = tiny_model(brisk_env(), learning_rate=1.0, init_cases=5, init_epochs=3)
    model.learn(3)
    assert model.num_timesteps == 3 and _finite(model)


def _diverging_fit(monkeypatch, at_episode):
    fit = VLearning._fit

    def diverging(self, states, values):
        if self.initialised and self.num_timesteps + 1 >= at_episode:
            raise TrainingDivergedError(f"VLearning: training diverged in episode {at_episode}")
        return fit(self, states, values)

    monkeypatch.setattr(VLearning, "_fit", diverging)


def test_the_training_script_says_which_checkpoint_to_resume_from(
    run_script, tmp_path, monkeypatch
):
    out = tmp_path / "net.pt"
    _diverging_fit(monkeypatch, at_episode=3)
    args = ("--out", str(out), "--agents", "2", "--episodes", "4", "--checkpoint-every", "1")
    args += ("--init-cases", "2", "--cases-per-episode", "1")
    code, _ = run_script(TRAIN_SCRIPT, *args)
    assert isinstance(code, str)  # sys.exit(message): exit status 1, message on stderr
    assert code.startswith("train_sa_cadrl.py: error: VLearning: training diverged in episode 3.")
    assert f"{out.with_suffix('.zip')} holds the last checkpoint" in code
    assert VLearning.load(out.with_suffix(".zip")).num_timesteps == 2
    assert not out.exists()  # no weight file from a diverged run
    # The advice works: the same command with a smaller rate resumes and finishes.
    monkeypatch.undo()
    monkeypatch.setattr("sys.argv", [TRAIN_SCRIPT, *args, "--learning-rate", "5e-4"])
    load_script(TRAIN_SCRIPT, "divergence_").main()
    record = json.loads(out.with_suffix(".json").read_text())
    assert record["episodes"] == 4
    assert [p["episodes"] for p in record["phases"]][-1] == [2, 4]


def test_train_says_when_no_checkpoint_was_written(tmp_path, monkeypatch):
    from agents.training import train

    _diverging_fit(monkeypatch, at_episode=1)
    with pytest.raises(TrainingDivergedError, match="no checkpoint was written before it"):
        train(
            tmp_path / "net.pt",
            agents=2,
            episodes=2,
            checkpoint_every=0,
            algo_kwargs=TINY,
            env_kwargs=SMALL_ENV,
        )
