"""Build hook: compile the generated C model and the C controller into shared libraries loaded with ctypes.

``twddr_gen._twddr_c``: the generated plant (``generated/twddr_model.c``) with the hand-written
controller library and whole-loop simulation (``src/twddr_gen/csrc/``), in double precision:
the simulator's fast path. ``twddr_gen._twddr_c_float``: the same with the controller in
``float`` (``-DTWDDR_FLOAT``; the plant stays double), to state the float build's error. Both
are optional: where no C compiler exists the build goes on without them and the runtime falls
back to the Python loop over the generated NumPy/math code (slower, same trajectory to rounding).

Flags: ``-O3 -fno-math-errno`` (unrolled RK4 loops, ``sqrt`` inline; nothing of ``-ffast-math``:
IEEE arithmetic and libm's functions unchanged) for the loop's speed (README, "Measured
figures"). The controller, planner, estimators and loop (``csrc/``) with ``-ffp-contract=off``:
no fused multiply-add, so that their arithmetic is the Python reference's operation for
operation (the C loop and the Python loop agree bit for bit, ``tests/test_cloop.py``). The
generated plant alone with ``-ffp-contract=fast -march=native``: fused multiply-adds and the
build machine's instruction set, which both loops call alike (the Python loop steps the plant
through the same compiled ``twddr_rk4_step_k``), so the equality holds while the plant, two thirds
of a simulated step, takes fewer instructions; equal to the unfused arithmetic to rounding
(``tests/test_generated_c.py`` compares it with the NumPy model to 1e-12). The library is built
for the machine it is installed on; ``TWDDR_PORTABLE=1`` (or a compiler that refuses the flags)
builds the plant with the common flags instead.
"""

import os

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

MODEL = "generated/twddr_model.c"
SOURCES = [MODEL, "src/twddr_gen/csrc/twddr_control.c", "src/twddr_gen/csrc/twddr_loop.c"]
INCLUDE = ["generated", "src/twddr_gen/csrc"]
COMMON = ["-std=c99", "-O3", "-fno-math-errno"]
FLAGS = COMMON + ["-ffp-contract=off"]
MODEL_FLAGS = COMMON + ["-ffp-contract=fast", "-march=native"]


class BuildExt(build_ext):
    """build_ext with the generated plant compiled apart, with :data:`MODEL_FLAGS` (module docstring)."""

    def build_extension(self, ext):
        if MODEL in ext.sources and os.environ.get("TWDDR_PORTABLE") != "1":
            from distutils.errors import CompileError  # setuptools' vendored distutils

            out = os.path.join(self.build_temp, ext.name.replace(".", "_"))
            try:
                objects = self.compiler.compile([MODEL], output_dir=out, include_dirs=ext.include_dirs,
                                                extra_postargs=MODEL_FLAGS, depends=ext.depends)
            except CompileError:
                objects = None  # the compiler refuses a flag: the plant with the others' flags
            if objects:  # (a newer MODEL still relinks the library: it stays among the dependencies)
                ext.sources = [s for s in ext.sources if s != MODEL]
                ext.depends = list(ext.depends) + [MODEL, MODEL.replace(".c", ".h")]
                ext.extra_objects = list(ext.extra_objects or []) + objects
        super().build_extension(ext)


setup(
    cmdclass={"build_ext": BuildExt},
    ext_modules=[
        Extension("twddr_gen._twddr_c", sources=SOURCES, include_dirs=INCLUDE, extra_compile_args=FLAGS,
                  optional=True),
        Extension("twddr_gen._twddr_c_float", sources=SOURCES, include_dirs=INCLUDE,
                  extra_compile_args=FLAGS + ["-DTWDDR_FLOAT"], optional=True),
    ]
)
