"""crowdnav-gym: the world of socially aware navigation (SA-CADRL, Chen et al., IROS 2017).

Importing the package registers with Gymnasium ``CrowdNav-v0`` (holonomic agent 0, open
space), ``CrowdNavDiffDrive-v0`` (``vehicle="diff_drive"``) and ``CrowdNavObstacles-v0``
(``scenario="pillars"``: a walled hall with pillars). Keyword arguments of
``gymnasium.make`` override their defaults; ``config=`` replaces them (an explicit
config is whole), and keyword arguments then override the config.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

import gymnasium

from crowdnav_gym.config import CrowdNavConfig
from crowdnav_gym.env import CrowdNavEnv
from crowdnav_gym.scenarios import Case
from crowdnav_gym.world import Trajectory, World

__all__ = ["Case", "CrowdNavConfig", "CrowdNavEnv", "Trajectory", "World", "ENV_IDS"]
__version__ = "0.1.0"

#: Every env id this package registers.
ENV_IDS = ("CrowdNav-v0", "CrowdNavDiffDrive-v0", "CrowdNavObstacles-v0")
# Each id's defaults live on its class (CrowdNavEnv.id_defaults), not in the registered
# kwargs: gymnasium.make merges those into the user's, and the env could then not tell
# an id's default from an explicit keyword, which must win over config=.
_ENTRY_POINTS = {
    "CrowdNav-v0": "crowdnav_gym.env:CrowdNavEnv",
    "CrowdNavDiffDrive-v0": "crowdnav_gym.env:CrowdNavDiffDriveEnv",
    "CrowdNavObstacles-v0": "crowdnav_gym.env:CrowdNavObstaclesEnv",
}


def _register() -> None:
    # Re-importing (or reloading) the package must not register twice.
    for env_id in ENV_IDS:
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=_ENTRY_POINTS[env_id],
                disable_env_checker=False,
            )


_register()

#: The package's modules, each imported on first use as an attribute: the README's
#: ``crowdnav_gym.render.plot_trajectory`` works after ``import crowdnav_gym`` alone,
#: while importing the package does not pay for matplotlib, pymunk or the ORCA solver.
SUBMODULES = (
    "actions",
    "config",
    "crowd",
    "env",
    "geometry",
    "joint_state",
    "maps",
    "metrics",
    "navigation",
    "norms",
    "orca",
    "orca_lp",
    "orca_obstacles",
    "physics",
    "raycast",
    "render",
    "rewards",
    "scenarios",
    "vehicle",
    "world",
)

if TYPE_CHECKING:
    # Type checkers see them as the imports they stand for; a module __getattr__ would
    # make every misspelt attribute of the package type as Any.
    from crowdnav_gym import (  # noqa: F401
        actions,
        config,
        crowd,
        env,
        geometry,
        joint_state,
        maps,
        metrics,
        navigation,
        norms,
        orca,
        orca_lp,
        orca_obstacles,
        physics,
        raycast,
        render,
        rewards,
        scenarios,
        vehicle,
        world,
    )
else:

    def __getattr__(name: str) -> Any:
        if name in SUBMODULES:
            return importlib.import_module(f"{__name__}.{name}")
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *SUBMODULES})
