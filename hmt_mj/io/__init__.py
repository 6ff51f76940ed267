"""Files in and out (layer 6): measured bench runs and Rerun recordings.

:mod:`.measurement` reads and writes the bench data contract (CSV, Parquet, MDF 4) with strict
validation; :mod:`.recording` writes a run to Rerun (the only module importing ``rerun``) and
:mod:`.viewer` starts the Rerun viewer. A new reader goes into :mod:`.measurement`.
"""
