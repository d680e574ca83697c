"""crowdnav-gym: the world of socially aware navigation (SA-CADRL, Chen et al., IROS 2017).

Importing the package registers ``CrowdNav-v0`` with Gymnasium.
"""

from __future__ import annotations

import gymnasium

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.env import CrowdNavEnv
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import Trajectory, World

__all__ = ["Case", "CrowdNavConfig", "CrowdNavEnv", "Trajectory", "World", "ENV_IDS"]
__version__ = "0.1.0"

#: Every env id this package registers.
ENV_IDS = ("CrowdNav-v0",)


def _register() -> None:
    # Re-importing (or reloading) the package must not register twice.
    if "CrowdNav-v0" not in gymnasium.registry:
        gymnasium.register(
            id="CrowdNav-v0",
            entry_point="crowdnav_gym.env:CrowdNavEnv",
            disable_env_checker=False,
        )


_register()
