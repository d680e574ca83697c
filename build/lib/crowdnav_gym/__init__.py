"""crowdnav-gym: the world of socially aware navigation (SA-CADRL, Chen et al., IROS 2017).

Importing the package registers with Gymnasium ``CrowdNav-v0`` (holonomic agent 0, open
space), ``CrowdNavDiffDrive-v0`` (``vehicle="diff_drive"``) and ``CrowdNavObstacles-v0``
(``scenario="pillars"``: a walled hall with pillars). Keyword arguments of
``gymnasium.make`` override their defaults.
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
ENV_IDS = ("CrowdNav-v0", "CrowdNavDiffDrive-v0", "CrowdNavObstacles-v0")
_DEFAULTS = {
    "CrowdNav-v0": {},
    "CrowdNavDiffDrive-v0": {"vehicle": "diff_drive"},
    "CrowdNavObstacles-v0": {"scenario": "pillars"},
}


def _register() -> None:
    # Re-importing (or reloading) the package must not register twice.
    for env_id in ENV_IDS:
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="crowdnav_gym.env:CrowdNavEnv",
                disable_env_checker=False,
                kwargs=dict(_DEFAULTS[env_id]),
            )


_register()
