"""Build hook: compile the generated C model and the C controller into shared libraries loaded with ctypes.

``twddr_gen._twddr_c``: the generated plant (``generated/twddr_model.c``) with the hand-written
controller library and whole-loop simulation (``src/twddr_gen/csrc/``), in double precision:
the simulator's fast path. ``twddr_gen._twddr_c_float``: the same with the controller in
``float`` (``-DTWDDR_FLOAT``; the plant stays double), to state the float build's error. Both
are optional: where no C compiler exists the build goes on without them and the runtime falls
back to the Python loop over the generated NumPy/math code (slower, same trajectory).
``-ffp-contract=off``: no fused multiply-add, so the C arithmetic is the Python reference's;
``-O3 -fno-math-errno`` (unrolled RK4 loops, ``sqrt`` inline; nothing of ``-ffast-math``: IEEE
arithmetic and libm's functions unchanged) for the loop's speed (README, "Measured figures").
"""

from setuptools import Extension, setup

SOURCES = ["generated/twddr_model.c", "src/twddr_gen/csrc/twddr_control.c", "src/twddr_gen/csrc/twddr_loop.c"]
INCLUDE = ["generated", "src/twddr_gen/csrc"]
FLAGS = ["-std=c99", "-O3", "-fno-math-errno", "-ffp-contract=off"]

setup(
    ext_modules=[
        Extension("twddr_gen._twddr_c", sources=SOURCES, include_dirs=INCLUDE, extra_compile_args=FLAGS,
                  optional=True),
        Extension("twddr_gen._twddr_c_float", sources=SOURCES, include_dirs=INCLUDE,
                  extra_compile_args=FLAGS + ["-DTWDDR_FLOAT"], optional=True),
    ]
)
