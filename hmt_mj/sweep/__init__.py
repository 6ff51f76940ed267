"""Headless batch sweeps (layer 10).

A sweep is a TOML spec (:mod:`.spec`) expanded into runs, executed in a process pool or on Dask
(:mod:`.executors`, one run: :mod:`.runner`), stored as one Parquet table with a resume journal
(:mod:`.store`) and analysed (:mod:`.stats`). :mod:`.core` ties them together.
"""
