"""Build of the one C extension, ``sim2d._armstep`` (everything else is in pyproject.toml).

It holds the C loops of the tipping twin (sim2d.arm_native), of the serpentine
chain (sim2d.serpentine_native) and of World.follow (sim2d.world_native). The
extension is optional: without a C compiler the package installs without it and
the twins step in Python (same results, slower).
"""

import sys

from setuptools import Extension, setup

# no fused multiply-add: every product and sum must round as Python's do
FLAGS = [] if sys.platform == "win32" else ["-O2", "-ffp-contract=off", "-fno-fast-math"]

setup(
    ext_modules=[
        Extension(
            "sim2d._armstep",
            sources=["sim2d/_armstep.c", "sim2d/_chainstep.c", "sim2d/_followstep.c"],
            depends=["sim2d/_armstep.h"],
            extra_compile_args=FLAGS,
            optional=True,
        )
    ]
)
