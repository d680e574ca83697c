"""The package's modules as attributes of the package after a bare ``import
crowdnav_gym``, as the README writes them, imported only when first used."""

import subprocess
import sys
from pathlib import Path

import crowdnav_gym

PACKAGE = Path(crowdnav_gym.__file__).parent


def test_every_public_module_of_the_package_is_listed():
    files = {p.stem for p in PACKAGE.glob("*.py") if not p.stem.startswith("_")}
    assert set(crowdnav_gym.SUBMODULES) == files


def test_a_fresh_interpreter_reaches_the_modules_through_the_package_alone():
    code = """
import sys
import crowdnav_gym
lazy = [m for m in crowdnav_gym.SUBMODULES if f"crowdnav_gym.{m}" not in sys.modules]
assert "render" in lazy and "maps" in lazy, lazy  # not paid for by the import
assert callable(crowdnav_gym.render.plot_trajectory)
assert callable(crowdnav_gym.metrics.case_metrics)
assert crowdnav_gym.maps is sys.modules["crowdnav_gym.maps"]
assert "render" in dir(crowdnav_gym)
try:
    crowdnav_gym.rendr
except AttributeError as e:
    print(e)
"""
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    assert out.stdout.strip() == "module 'crowdnav_gym' has no attribute 'rendr'"
