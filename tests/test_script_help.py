"""Every script's ``--help`` as a user sees it: it runs, its description is a whole
sentence (the docstring's first paragraph, not its first line), and every argument says
what it is for. Scripts are found by glob, so a new one is covered too."""

from __future__ import annotations

import ast
import os
import re
import runpy
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from agents.cli import description

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = sorted(
    p.relative_to(ROOT).as_posix()
    for folder in ("examples", "benchmarks")
    for p in ROOT.glob(f"{folder}/*.py")
)


@pytest.fixture(scope="module")
def helps() -> dict[str, subprocess.CompletedProcess[str]]:
    """``python SCRIPT --help`` of every script, run side by side (each imports numpy,
    torch or matplotlib: a few seconds alone), at a fixed width so that the wrapping
    does not depend on the terminal."""
    env = {**os.environ, "COLUMNS": "100"}

    def run(script: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, script, "--help"],
            cwd=ROOT,
            env=env,
            capture_output=True,
            text=True,
            timeout=60,
        )

    with ThreadPoolExecutor(max_workers=len(SCRIPTS)) as pool:
        return dict(zip(SCRIPTS, pool.map(run, SCRIPTS), strict=True))


def test_the_scripts_are_found() -> None:
    assert "examples/train_sa_cadrl.py" in SCRIPTS and "benchmarks/table1.py" in SCRIPTS


def _entries(text: str) -> dict[str, str]:
    """Each argument argparse lists (``  --flag X  help``, or its help on the lines
    below, indented further) mapped to its help text ('' if it has none)."""
    entries: dict[str, str] = {}
    last = None
    for line in text.splitlines():
        if re.match(r"  \S", line):  # an argument: "  -x", "  --flag F" or "  records"
            last, *rest = re.split(r"\s{2,}", line.strip(), maxsplit=1)
            entries[last] = "".join(rest)
        elif last is not None and re.match(r"   +\S", line):  # its help, continued
            entries[last] = f"{entries[last]} {line.strip()}".strip()
        else:
            last = None
    return entries


@pytest.mark.parametrize("script", SCRIPTS)
def test_help_runs_and_describes_the_script_in_whole_sentences(script: str, helps) -> None:
    done = helps[script]
    assert done.returncode == 0, done.stderr
    blocks = done.stdout.split("\n\n")
    assert blocks[0].startswith("usage: ")
    # The description comes between the usage and the first section of arguments.
    assert not re.match(r"\S[^\n]*:\n ", blocks[1]), f"{script} has no description"
    text = " ".join(blocks[1].split())
    assert text.endswith((".", ":", ")")), f"{script}: description ends mid-sentence: {text!r}"
    # The whole first paragraph of the docstring, read without running the script.
    doc = ast.get_docstring(ast.parse((ROOT / script).read_text()), clean=False)
    assert text == " ".join(description(doc).split())


@pytest.mark.parametrize("script", SCRIPTS)
def test_every_argument_has_help_and_shows_its_default_once(script: str, helps) -> None:
    entries = _entries(helps[script].stdout)
    assert any(name.startswith("-h") for name in entries), entries
    missing = [name for name, text in entries.items() if not text]
    assert not missing, f"{script}: no help for {missing}"
    # argparse's "(default: X)" beside one written by hand ("default: X", "(default X)").
    said = re.compile(r"\bdefault:|\(default\b")
    twice = [name for name, text in entries.items() if len(said.findall(text)) > 1]
    assert not twice, f"{script}: default given twice for {twice}"


def test_plot_training_writes_to_outputs_by_default_not_the_shipped_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    shipped = ROOT / "agents" / "weights" / "training.png"
    before = shipped.stat().st_mtime_ns
    monkeypatch.chdir(tmp_path)  # outputs/ is made here, as it is missing
    monkeypatch.setattr("sys.argv", ["examples/plot_training.py"])
    runpy.run_path(str(ROOT / "examples" / "plot_training.py"), run_name="__main__")
    out = Path("outputs") / "training.png"
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert (tmp_path / out).stat().st_size > 1000
    assert shipped.stat().st_mtime_ns == before


#: A script named in the docs and the words after it, up to the end of its code span or
#: line (a shell line continued with a backslash included).
_DOC_COMMAND = re.compile(r"((?:examples|benchmarks)/\w+\.py)([^`\n]*(?:\\\n[^`\n]*)*)")


def test_every_flag_the_docs_give_a_script_is_one_it_takes(helps) -> None:
    """The README and docs/ quote commands to copy; a flag renamed or dropped in a
    script would leave them failing with argparse's "unrecognized arguments"."""
    docs = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    wrong, seen = [], 0
    for doc in docs:
        for match in _DOC_COMMAND.finditer(doc.read_text()):
            script, words = match.group(1), match.group(2).replace("\\\n", " ")
            if script not in helps:
                wrong.append(f"{doc.name}: {script} does not exist")
                continue
            known = set(re.findall(r"--[a-z][a-z0-9-]*", helps[script].stdout))
            for flag in re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", words):
                seen += 1
                if flag not in known:
                    wrong.append(f"{doc.name}: {script} {flag}")
    assert seen >= 15  # the docs' commands were found
    assert not wrong, wrong
