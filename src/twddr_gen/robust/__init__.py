"""``python -m twddr_gen.robust``: robustness as the verdict (commands layer).

- :mod:`.execute`   runs a planned study on Dask (a LocalCluster or any cluster), in chunks
- :mod:`.outputs`   runs.csv, summary.json, report.md and the PNGs, written all at once
- :mod:`.roa_output` the region of attraction: roa.json, the heat map, ``robust roa``
- :mod:`.cli`       the command line (``__main__`` calls it)
- :mod:`.bench`     ``make bench-robust``

The planning, the runs and the statistics are :mod:`twddr_gen.sim.study`; the robot's
distributions :mod:`twddr_gen.config.uncertainty`.
"""
