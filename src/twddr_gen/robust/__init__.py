"""``python -m twddr_gen.robust``: robustness as the verdict (commands layer).

- :mod:`.roa_output`  the region of attraction: ``roa.json``, its heat map and the ``roa``
                      command (:func:`.roa_output.roa_main`); the runs are
                      :mod:`twddr_gen.sim.roa`
"""
