"""Layer ``controllers``: what a robot's firmware runs, and nothing else.

- :mod:`.pid`      the discrete PID of paper eq. (68): derivative filter, saturation,
                   anti-windup
- :mod:`.cascade`  the cascade of Fig. 9 (pitch, forward velocity, yaw rate), its loop
                   signs and the torque limit
- :mod:`.planner`  the artificial-potential-field planner of Section 5, eq. (58)-(67)

Rule (tests/test_layers.py): modules here import only the standard library, NumPy and
:mod:`twddr_gen.core.schema` (the declaration vocabulary of settings). No python-control, no
plotting, no file formats: those live in the layers above.
"""
