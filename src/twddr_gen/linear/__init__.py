"""Layer ``linear``: linear analysis and gain design on the derived linear model.

- :mod:`.pid`       the linear model of the runtime PID (continuous and sampled)
- :mod:`.loops`     the three loop plants of Fig. 9 from ``model.linear_system()``
- :mod:`.analysis`  margins, step responses, sampled-data checks of one loop
- :mod:`.design`    gain design meeting stated targets

The only layer besides :mod:`twddr_gen.model` that imports python-control. Imports
``config``, ``controllers``, ``model`` and ``params``; never ``sim`` or a command.
"""
