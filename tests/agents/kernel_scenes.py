"""Joint states for the tests of the compiled kernels against the numpy path."""

import math

import numpy as np

from agents.rollout import simulate
from crowdnav_gym.joint_state import BON, DA, DG, EGO_DIM, OTHER_DIM, OVX, OVY, PHI, PSI, PX, PY


def dense_states(rng, n, k):
    """Joint states with neighbours all around, some virtual, many in the sets."""
    js = np.zeros((n, EGO_DIM + OTHER_DIM * k))
    js[:, DG] = rng.uniform(0.0, 10.0, n)
    js[:, 1] = rng.uniform(0.3, 1.8, n)  # v_pref
    js[:, 2:4] = rng.normal(0.0, 0.7, (n, 2))
    js[:, PSI] = rng.uniform(-math.pi, math.pi, n)
    js[:, 5] = rng.uniform(0.2, 0.5, n)
    nb = js[:, EGO_DIM:].reshape(n, k, OTHER_DIM)
    nb[..., PX : PY + 1] = rng.normal(0.0, 3.0, (n, k, 2))
    nb[..., OVX : OVY + 1] = rng.normal(0.0, 1.0, (n, k, 2))
    nb[..., 4] = rng.uniform(0.2, 0.5, (n, k))
    nb[..., DA] = np.hypot(nb[..., PX], nb[..., PY])
    nb[..., PHI] = rng.uniform(-math.pi, math.pi, (n, k))
    nb[..., BON] = rng.random((n, k)) < 0.8
    # Exact ties of the closest neighbour (a virtual slot replicating a real one) and
    # headings on the sets' bounds.
    if k > 1:
        nb[::7, 1] = nb[::7, 0]
        nb[::7, 1, BON] = 0.0
    nb[::11, 0, PHI] = js[::11, PSI, None][:, 0] + 3 * math.pi / 4
    return js


def numpy_rounds_as_libm() -> bool:
    """Whether numpy's float64 sin, cos, arctan2 and power return libm's results here, as
    the compiled step (which calls libm) needs to match the numpy path bit for bit. On
    CPUs with AVX-512, numpy may take its own SIMD versions, which can differ in the last
    bit; the two paths then agree to rounding only."""
    x = np.random.default_rng(0).uniform(-10.0, 10.0, 4096)
    y = np.roll(x, 1)
    return (
        all(np.sin(x)[i] == math.sin(v) and np.cos(x)[i] == math.cos(v) for i, v in enumerate(x))
        and all(np.arctan2(y, x)[i] == math.atan2(y[i], v) for i, v in enumerate(x))
        and all(np.power(0.94, x)[i] == math.pow(0.94, v) for i, v in enumerate(x))
    )


def positions(policy, cases, config):
    """The agents' positions over each case's trajectory, every agent driven by ``policy``."""
    return [
        simulate(c, policy, config, np.random.default_rng(i)).trajectory.position
        for i, c in enumerate(cases)
    ]
