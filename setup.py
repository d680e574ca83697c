"""The optional compiled part of the package; everything else is in pyproject.toml.

``agents._step_kernel`` computes the lookahead's step, free runs and smoothness cost,
``agents._norm_kernel`` the norm policies' R_norm over the horizon, and
``crowdnav_gym._vehicle_kernel`` the differential drive's stopping paths for the action
mask, in C, with the numpy path's values (see ``agents/_step_kernel.c``,
``agents/_norm_kernel.c`` and ``crowdnav_gym/_vehicle_kernel.c``). They are optional:
where no C compiler is found the install goes on without them and the numpy path runs,
with the same results, slower.
"""

import sys

from setuptools import Extension, setup

# No fused multiply-adds: the kernel must round each operation as numpy does.
FLAGS = [] if sys.platform == "win32" else ["-O2", "-ffp-contract=off"]

setup(
    ext_modules=[
        Extension(
            f"agents.{name}",
            [f"agents/{name}.c"],
            depends=["agents/_kernel_common.h", "crowdnav_gym/_numpy_semantics.h"],
            extra_compile_args=FLAGS,
            optional=True,
        )
        for name in ("_norm_kernel", "_step_kernel")
    ]
    + [
        Extension(
            "crowdnav_gym._vehicle_kernel",
            ["crowdnav_gym/_vehicle_kernel.c"],
            depends=["crowdnav_gym/_numpy_semantics.h"],
            extra_compile_args=FLAGS,
            optional=True,
        )
    ]
)
