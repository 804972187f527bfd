"""Layer ``linear``: linear analysis and gain design on the derived linear model.

- :mod:`.pid`       the linear model of the runtime PID, eq. (68) (continuous and sampled)
- :mod:`.loops`     the three loop plants of Fig. 9 from ``model.linear_system()``
- :mod:`.transfer`  transfer functions with exact roots at the origin
- :mod:`.margins`   crossovers, gain margins both ways, peak sensitivity
- :mod:`.response`  step metrics and the modal step response
- :mod:`.sampled`   the hold-equivalent closed loop under the discrete PIDs
- :mod:`.analysis`  everything reported about one loop (:func:`.analysis.analyse_loop`)
- :mod:`.checks`    the design targets checked on an analysis
- :mod:`.search`    cached objective, Nelder-Mead, log-gain grid
- :mod:`.design`    gain design meeting stated targets

The only layer besides :mod:`twddr_gen.model` that imports python-control. Imports
``config``, ``controllers``, ``model`` and ``params``; never ``closedloop`` or a command.
"""
