"""Studies: many evaluations as resumable cells, each cell's report a JSON file that is
written once it is complete, and summaries (tables, plots) read back from those files.

``python -m legnav_jax.study system``: the whole VP-Nav system against its ablations and
the wheeled baseline over flat and hard conditions (:mod:`legnav_jax.study.system`).
"""
