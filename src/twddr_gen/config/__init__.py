"""Layer ``config``: everything a closed-loop run depends on besides the robot, in files.

- :mod:`.gains`     gain files (three PID tables) and Table 1's gains, :data:`.gains.TABLE1`
- :mod:`.settings`  :class:`.settings.SimSettings`: gains, planner, actuator limits,
                    disturbances, moving target, run lengths, sample time, mu, seed
- :mod:`.profiles`  profiles: one TOML file per :class:`.settings.SimSettings` (plus tuner
                    targets)

Imports the ``controllers`` and ``params`` layers below it; never ``closedloop``, ``linear`` or a
command.
"""
