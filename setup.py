"""Build hook: compile the generated C model into a shared library loaded with ctypes.

The library (``twddr_gen._twddr_c``) is the simulator's fast path. It is optional: where
no C compiler exists the build goes on without it and the runtime falls back to the
generated NumPy/math code (slower, same trajectory).
"""

from setuptools import Extension, setup

setup(
    ext_modules=[
        Extension(
            "twddr_gen._twddr_c",
            sources=["generated/twddr_model.c"],
            include_dirs=["generated"],
            extra_compile_args=["-std=c99", "-O2"],
            optional=True,
        )
    ]
)
