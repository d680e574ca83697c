"""Types of the optional compiled kernel ``crowdnav_gym/_vehicle_kernel.c`` (setup.py).

Arrays are passed as buffers (read: ``y*``, written in place: ``w*``) of the layout the
callers in :mod:`crowdnav_gym.vehicle` and :mod:`crowdnav_gym.raycast` build; the tuples
hold sizes (``n``), parameters (``d``) and flags (``p``) in the C code's order."""

from typing_extensions import Buffer

def hold(
    vel: Buffer,
    steps: Buffer,
    path: Buffer,
    end: Buffer,
    sizes: tuple[int, int],
    start: tuple[float, float, float, float, float],
    params: tuple[float, ...],
    /,
) -> float:
    """Positions while steering toward each velocity for its hold; see crowdnav_gym.vehicle."""

def brake(
    end: Buffer,
    paths: Buffer,
    sizes: tuple[int, int, int, int],
    params: tuple[float, float, float],
    /,
) -> None:
    """Positions while braking to a halt from hold()'s end states; see crowdnav_gym.vehicle."""

def clear(
    paths: Buffer,
    edges: Buffer,
    out: Buffer,
    sizes: tuple[int, int, int],
    radius: float,
    /,
) -> None:
    """Which paths keep a disc clear of every edge; see crowdnav_gym.raycast.paths_clear."""
