"""The optional compiled part of the package; everything else is in pyproject.toml.

``agents._norm_kernel`` computes the norm policies' R_norm over the lookahead horizon
in C, bit for bit as the numpy path does (see ``agents/_norm_kernel.c``). It is
optional: where no C compiler is found the install goes on without it and the numpy
path runs, with the same results, a little slower.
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
            depends=["agents/_kernel_math.h"],
            extra_compile_args=FLAGS,
            optional=True,
        )
        for name in ("_norm_kernel", "_step_kernel")
    ]
)
