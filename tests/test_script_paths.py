"""Bad paths given to the training and plotting scripts (and to ``agents.training.train``)
are usage errors naming what was wrong and what is allowed, before anything is trained,
drawn or written: each of these once trained in full and then crashed, overwrote its own
checkpoint, or wrote somewhere other than it said."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

import agents
from agents import training
from agents.training import SettingsError, train

TRAIN_SCRIPT = "examples/train_sa_cadrl.py"
PLOT_SCRIPT = "examples/plot_training.py"


class _Trained(Exception):
    """Raised where a run would build (or resume) its model: reaching it means the
    paths were let through."""


@pytest.fixture
def no_training(monkeypatch: pytest.MonkeyPatch) -> None:
    """Stops a run where its model would be made, so that a path refused too late (or
    not at all) fails the test at once instead of training for minutes."""

    def refuse(*args: object, **kwargs: object) -> None:
        raise _Trained

    monkeypatch.setattr(training, "VLearning", refuse)
    monkeypatch.setattr(training, "_resume", refuse)


def _files(folder: Path) -> set[Path]:
    return set(folder.rglob("*"))


@pytest.mark.parametrize(
    "args, named",
    [
        (["--out", "m.zip"], "the checkpoint is written beside the weights"),
        (["--out", "m.json"], "the record is written beside the weights"),
        (["--out", "adir"], "got 'adir', a folder; allowed: a weight file path"),
        (["--out", "new/"], "got 'new/', a folder; allowed: a weight file path"),
        (["--out", ""], "train out: got ''; allowed: a weight file path"),
        (["--out", "afile/m.pt"], "afile is a file, not a folder"),
        (["--out", "w.pt", "--tensorboard", "afile"], "tensorboard_log: got 'afile', but"),
        (["--out", "w.pt", "--tensorboard", ""], "train tensorboard_log: got ''"),
    ],
)
def test_the_training_script_refuses_a_bad_output_path_before_training(
    args: list[str], named: str, run_script, no_training, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    before = _files(tmp_path)
    code, err = run_script(TRAIN_SCRIPT, *args)
    assert code == 2 and "error: " in err and named in err and "allowed: " in err
    assert _files(tmp_path) == before  # nothing written


def test_a_zip_output_names_the_checkpoint_clash_and_a_path_that_works(
    run_script, no_training, tmp_path: Path
) -> None:
    code, err = run_script(TRAIN_SCRIPT, "--out", str(tmp_path / "runs" / "m.zip"))
    assert code == 2 and "<out>.zip, the same file" in err
    assert repr(str(tmp_path / "runs" / "m.pt")) in err
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize(
    "out, kwargs, named",
    [
        ("m.zip", {}, "the checkpoint is written beside the weights as <out>.zip"),
        ("M.ZIP", {}, "the checkpoint is written beside the weights as <out>.zip"),
        ("m.json", {}, "the record is written beside the weights as <out>.json"),
        ("adir", {}, "a folder; allowed: a weight file path"),
        ("", {}, "train out: got ''"),
        ("afile/m.pt", {}, "afile is a file, not a folder"),
        ("w.pt", {"tensorboard_log": "afile"}, "train tensorboard_log: got"),
        ("w.pt", {"tensorboard_log": "afile/tb"}, "afile is a file, not a folder"),
    ],
)
def test_train_refuses_a_bad_output_path_before_training(
    out: str, kwargs: dict, named: str, no_training, tmp_path: Path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    before = _files(tmp_path)
    with pytest.raises(SettingsError, match="allowed: ") as info:
        train(out, agents=2, episodes=1, **kwargs)
    assert named in str(info.value)
    assert _files(tmp_path) == before  # nothing trained or written


def test_train_refuses_an_output_whose_checkpoint_path_is_a_folder(
    no_training, tmp_path: Path
) -> None:
    (tmp_path / "w.zip").mkdir()
    with pytest.raises(SettingsError, match=r"w\.zip \(where its checkpoint goes\) is a folder"):
        train(tmp_path / "w.pt", agents=2, episodes=1)


def test_train_lets_good_paths_through_to_training(no_training, tmp_path: Path) -> None:
    # A folder yet to be made, an existing weight file, an existing TensorBoard folder
    # and one yet to be made are all fine: the run gets as far as making its model.
    (tmp_path / "old.pt").write_bytes(b"weights")
    (tmp_path / "tb").mkdir()
    for out, tb in [
        (tmp_path / "new" / "w.pt", None),
        (str(tmp_path / "old.pt"), str(tmp_path / "tb")),
        (tmp_path / "w", tmp_path / "tb" / "more"),
    ]:
        with pytest.raises(_Trained):
            train(out, agents=2, episodes=1, tensorboard_log=tb)


@pytest.fixture
def record(tmp_path: Path) -> Path:
    """A copy of a shipped training record, to plot."""
    path = tmp_path / "cadrl.json"
    shutil.copy(agents.weights_path("cadrl").with_suffix(".json"), path)
    return path


@pytest.mark.parametrize(
    "make, named",
    [
        (lambda d: d / "missing.json", "missing.json: no such file"),
        (lambda d: _write(d / "bad.json", "{"), "bad.json is not valid JSON"),
        (lambda d: _write(d / "list.json", "[]"), "list.json has no training_curve"),
        (lambda d: _write(d / "no.json", '{"a": 1}'), "no.json has no training_curve"),
        (
            lambda d: _write(d / "odd.json", '{"training_curve": [{"episode": 1}]}'),
            "odd.json: training_curve[0] is not a validation",
        ),
        (lambda d: shutil.copy(agents.weights_path("cadrl"), d / "w.pt"), "w.pt is not text"),
        (lambda d: _folder(d / "adir"), "adir is a folder"),
    ],
)
def test_the_plot_refuses_a_record_it_cannot_plot(
    make, named: str, run_script, tmp_path: Path
) -> None:
    path = Path(make(tmp_path))
    out = tmp_path / "curves.png"
    code, err = run_script(PLOT_SCRIPT, str(path), "--out", str(out))
    assert code == 2 and "error: record " in err and named in err
    assert "allowed: the .json record" in err
    assert not out.exists()


def _write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def _folder(path: Path) -> Path:
    path.mkdir()
    return path


@pytest.mark.parametrize(
    "out, named, lists_formats",
    [
        ("nodir/x.png", "nodir does not exist", False),
        ("afile/x.png", "afile is a file, not a folder", False),
        ("x.xyz", "format '.xyz' cannot be written", True),
        ("x", "x: no extension", True),
        ("adir", "adir is a folder", True),
        ("adir/", "adir/ is a folder", True),
        ("", "--out is empty", True),
    ],
)
def test_the_plot_refuses_an_output_it_cannot_write(
    out: str, named: str, lists_formats: bool, record: Path, run_script, tmp_path, monkeypatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("")
    before = _files(tmp_path)
    code, err = run_script(PLOT_SCRIPT, str(record), "--out", out)
    assert code == 2 and named in err and "allowed: a picture path" in err
    assert (".png" in err and ".pdf" in err) == lists_formats
    assert _files(tmp_path) == before  # e.g. no adir.png beside the folder


def test_the_plot_writes_the_file_it_names(
    record: Path, tmp_path: Path, monkeypatch, capsys
) -> None:
    import runpy

    out = tmp_path / "curves.svg"
    monkeypatch.setattr("sys.argv", [PLOT_SCRIPT, str(record), "--out", str(out)])
    runpy.run_path(str(Path(__file__).resolve().parents[1] / PLOT_SCRIPT), run_name="__main__")
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert out.read_text().startswith("<?xml") and json.loads(record.read_text())
