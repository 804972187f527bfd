"""Layer ``closedloop``: the closed loop of paper Section 7 on the generated nonlinear model.

- :mod:`.disturbances`  the random impulse trains of 7.1/7.2, seeded per stream
- :mod:`.spec`          :class:`.spec.RunSpec`: one run described (controller, set points, disturbances,
                        robot, sensors, delay, plant, integrator), its values checked once
- :mod:`.engine`        :func:`.engine.simulate`: runs a RunSpec on its plant (C loop, Python loop or MuJoCo)
- :mod:`.pyloop`        the rolling plant's loop in Python: sampled controller, zero-order hold, RK4
                        through :mod:`twddr_gen.model` (the reference)
- :mod:`.cloop`         the same loop in C, one call per run (or per batch of runs)
- :mod:`.contact`       the plant with contacts (MuJoCo, optional), :mod:`.mjcf` its robot
- :mod:`.trajectory`    :class:`.trajectory.Trajectory`, what a run records, on either plant
- :mod:`.scenarios`     the runs 7.1 ... 7.5 (:data:`.scenarios.SCENARIO_IDS`)
- :mod:`.metrics`       metrics with units in their names, the paper's claims
- :mod:`.impulse`       one impulse on the closed loop and the survival criteria
- :mod:`.bisection`     the bisection of the limits map
- :mod:`.limits`        the limits map: largest survivable impulse per torque limit
                        (figure, files and CLI: :mod:`twddr_gen.simulate.limits_map`)

Imports ``config``, ``controllers``, ``model`` and ``params``; never ``linear``, plotting
or a command.
"""
