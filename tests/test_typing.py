"""The packages ship py.typed, so users' type checkers read their hints: the README's
usage, written as a user would (tests/data/typed_usage.py), must pass mypy --strict; and
the packages themselves type-check with the project's settings (pyproject.toml)."""

from __future__ import annotations

from pathlib import Path

import pytest
from mypy import api

from agents.sb3.vlearning import FIXED_RANGES, SETTING_RANGES, VLearning

ROOT = Path(__file__).resolve().parents[1]
USAGE = ROOT / "tests" / "data" / "typed_usage.py"


def test_readme_usage_type_checks_strictly(tmp_path: Path) -> None:
    # The editable install's import hook is invisible to mypy: the checkout goes on its
    # path. Errors inside the packages are not reported (follow_imports = silent), as a
    # user's checker reports none in installed packages; their hints are what counts.
    config = tmp_path / "mypy.ini"
    config.write_text(f"[mypy]\nmypy_path = {ROOT}\nfollow_imports = silent\n")
    stdout, stderr, status = api.run(
        [
            "--config-file",
            str(config),
            "--strict",
            "--cache-dir",
            str(tmp_path / "cache"),
            "--no-error-summary",
            str(USAGE),
        ]
    )
    assert status == 0, f"mypy --strict {USAGE.name} (exit {status}):\n{stdout}{stderr}"


def test_the_packages_type_check_with_the_projects_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # `python -m mypy` from the checkout: pyproject.toml's [tool.mypy] names the files
    # (crowdnav_gym, agents) and the settings. A fresh cache: about 30 s on one core.
    monkeypatch.chdir(ROOT)
    stdout, stderr, status = api.run(
        ["--config-file", str(ROOT / "pyproject.toml"), "--cache-dir", str(tmp_path / "cache")]
    )
    assert status == 0, f"mypy over the packages (exit {status}):\n{stdout}{stderr}"


def test_vlearning_declares_every_setting_it_sets_by_name() -> None:
    # The constructor and update_settings set these with setattr; the class annotations
    # are what a type checker knows of them.
    declared = set(VLearning.__annotations__)
    assert set(SETTING_RANGES) | set(FIXED_RANGES) <= declared
