"""Layer ``closedloop``: the closed loop of paper Section 7 on the generated nonlinear model.

- :mod:`.disturbances`  the random impulse trains of 7.1/7.2, seeded per stream
- :mod:`.engine`        :func:`.engine.simulate`: sampled cascade, zero-order hold, RK4
                        through :mod:`twddr_gen.model` (compiled C fast path, Python fallback)
- :mod:`.scenarios`     the runs 7.1 ... 7.5 (:data:`.scenarios.SCENARIO_IDS`)
- :mod:`.metrics`       metrics with units in their names, the paper's claims
- :mod:`.impulse`       one impulse on the closed loop and the survival criteria
- :mod:`.bisection`     the bisection of the limits map
- :mod:`.limits`        the limits map: largest survivable impulse per torque limit
                        (figure, files and CLI: :mod:`twddr_gen.simulate.limits_map`)

Imports ``config``, ``controllers``, ``model`` and ``params``; never ``linear``, plotting
or a command.
"""
