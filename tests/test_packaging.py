"""The wheel a user installs: what `pip install` puts on their machine must hold the
shipped weights and find them from there, not from a checkout beside it."""

import importlib.util
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
import setuptools

import agents

ROOT = Path(__file__).resolve().parents[1]
#: What a checkout holds that the wheel is not built from.
NOT_SOURCE = (
    ".git",
    ".venv",
    "outputs",
    "build",
    "dist",
    "runs",
    "*.egg-info",
    "__pycache__",
    "*.so",
)


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """A wheel built from a copy of the checkout, so the build leaves nothing in it."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*NOT_SOURCE))
    cmd = [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps"]
    # Offline and quicker with this environment's setuptools, where it is new enough for
    # pyproject's build requirement; else pip fetches one.
    if int(setuptools.__version__.split(".")[0]) >= 77:
        cmd.append("--no-build-isolation")
    _run([*cmd, "-w", str(tmp / "dist"), str(src)])
    (built,) = (tmp / "dist").glob("crowdnav_gym-*.whl")
    return built


def _run(cmd: list[str], **kwargs) -> str:
    """``cmd``'s standard output; a failure shows its standard error."""
    done = subprocess.run(cmd, capture_output=True, text=True, **kwargs)
    assert done.returncode == 0, f"{cmd[:4]} failed:\n{done.stderr[-3000:]}"
    return done.stdout


def _learned_policies() -> list[str]:
    return [name for name in agents.POLICY_NAMES if name != "orca"]


@pytest.mark.slow
def test_the_wheel_ships_every_policys_weights_and_record_and_the_type_markers(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in _learned_policies():
        assert f"agents/weights/{name}.pt" in names
        assert f"agents/weights/{name}.json" in names
    assert {"crowdnav_gym/py.typed", "agents/py.typed"} <= names
    assert "crowdnav_gym/env.py" in names and "agents/sb3/__init__.py" in names
    # Scripts and tests stay in the checkout.
    assert not any(n.startswith(("tests/", "benchmarks/", "examples/")) for n in names)
    # The optional kernels this install could build (a C compiler is here) go into the
    # wheel too, each in its own package.
    for kernel in ("agents._step_kernel", "agents._norm_kernel", "crowdnav_gym._vehicle_kernel"):
        if importlib.util.find_spec(kernel) is None:
            continue
        stem = kernel.replace(".", "/")
        assert any(n.startswith(stem) and n.endswith((".so", ".pyd")) for n in names), kernel


@pytest.mark.slow
def test_an_installed_wheel_loads_its_own_weights_away_from_the_checkout(wheel, tmp_path):
    target = tmp_path / "site"
    pip = [sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(target)]
    _run([*pip, str(wheel)])
    probe = (
        "import agents, gymnasium as gym, crowdnav_gym\n"
        "print(agents.__file__)\n"
        "print(agents.weights_path('sa-cadrl-right'))\n"
        "env = gym.make('CrowdNav-v0', num_agents=2, norm='right')\n"
        "obs, _ = env.reset(seed=0)\n"
        "policy = agents.load_policy('sa-cadrl-right', env.unwrapped.config)\n"
        "print(env.action_space.contains(int(policy.act(obs))))\n"
    )
    # Run from elsewhere, with the installed copy first on the path: the checkout's
    # packages must not be what is found.
    env = {**os.environ, "PYTHONPATH": str(target)}
    out = _run([sys.executable, "-c", probe], cwd=tmp_path, env=env).split("\n")
    assert out[0].startswith(str(target))
    assert out[1].startswith(str(target)) and Path(out[1]).is_file()
    assert out[2] == "True"


def test_a_bare_pytest_imports_the_packages_not_the_test_folders():
    """`pytest`, not only `python -m pytest`, collects the suite: tests/crowdnav_gym and
    tests/agents, on the path through their conftest, had shadowed the packages."""
    pytest_script = Path(sys.executable).with_name("pytest")
    if not pytest_script.exists():
        pytest.skip("no pytest script beside this interpreter")
    files = ["tests/agents/test_crowd_obstacles.py", "tests/crowdnav_gym/test_obstacles.py"]
    out = subprocess.run(
        [str(pytest_script), "--collect-only", "-q", "-p", "no:cacheprovider", *files],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]


@pytest.mark.skipif(shutil.which("make") is None, reason="needs make")
def test_the_set_up_takes_torch_from_the_cpu_index_unless_told_otherwise():
    # PyPI's Linux torch wheels bundle CUDA (several GB): the README's set-up must not
    # resolve torch there by default. -n prints the recipe without running it.
    def torch_line(*overrides: str) -> str:
        out = subprocess.run(
            ["make", "-n", "-B", ".venv/bin/.installed", *overrides],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout
        (line,) = [x for x in out.splitlines() if '"torch' in x]
        return line

    cpu = "--extra-index-url https://download.pytorch.org/whl/cpu"
    assert '--no-deps "torch==2.13.0"' in torch_line() and cpu in torch_line()
    assert '"torch==2.5.1"' in torch_line("TORCH=torch==2.5.1")
    assert "--extra-index-url" not in torch_line("TORCH_INDEX=")
    # The README's by-hand line installs the same way.
    readme = (ROOT / "README.md").read_text().replace("\n", " ")
    by_hand = (
        "pip install --no-deps torch==2.13.0 --extra-index-url https://download.pytorch.org/whl/cpu"
    )
    assert by_hand in readme
