"""``python -m twddr_gen.robust``: robustness as the verdict (commands layer).

- :mod:`.execute`   runs a planned study on Dask (a LocalCluster or any cluster), in chunks
- :mod:`.outputs`   runs.csv, summary.json, report.md and the PNGs, written all at once
- :mod:`.roa_output` the region of attraction: roa.json, the heat map, ``robust roa``
- :mod:`.cli`       the command line (``__main__`` calls it)

The planning, the runs and the statistics are :mod:`twddr_gen.closedloop.study`; the robot's
distributions :mod:`twddr_gen.config.uncertainty`.
"""
