"""Measured test-bench runs: strict reading and writing of the measurement format, version 1.

A run is ``NAME.json`` (its description) plus exactly one data file, ``NAME.csv``,
``NAME.parquet`` or ``NAME.mf4`` (ASAM MDF 4), as defined in ``MEASUREMENT_FORMAT.md``. All three
forms go through the same validation. Columns arrive in the units test engineers read (r/min, bar,
N·m) and are converted to SI at load, under SI names that carry their unit suffix
(``w_in_rpm`` -> ``w_in_rad_s``, ``p_cl1_bar`` -> ``p_cl1_pa``). The one table that says how is
:data:`CHANNELS`.

Bad input is refused with one :class:`~hmt_mj.errors.InputError` whose message names the file,
the column or key and what is wrong; a refused file is never half-loaded. That includes a value
that its channel cannot physically take (a stroke outside -1..1, a pressure below vacuum) by
more than the channel's sensor margin: :data:`CHANNELS` states each range and its reason.

Modules
-------
:mod:`.channels` (the channel table), :mod:`.description` (``NAME.json``), :mod:`.run`
(:class:`MeasuredRun` and the sample checks), :mod:`.readers` (:func:`load_run`) and
:mod:`.writers` (:func:`save_run`); each imports only the ones before it.

Column-name rule
----------------
A column is *known* if its name is exactly a file column of :data:`CHANNELS`. Otherwise, if its
name (compared case-insensitively) equals a known quantity (``w_in``), or starts with a known
quantity followed by ``_`` (``w_in_rads``, ``w_in_rad_s``, ``p_cl1_psi``, ``tq_out_kNm``,
``u_stroke_pct``, ``TIME_S``), it is a *unit mismatch* and refused. The longest matching quantity
wins, so ``istroke_cmd_pct`` is a mismatch of ``istroke_cmd``. Every other name (``p_cl5_bar``,
``oil_temp_c``) is *unknown*: kept in :attr:`MeasuredRun.unknown_columns` as float64 in its file
values, ignored, and announced with an :class:`UnknownColumnWarning` naming the file and column.
Unknown columns must still hold numbers; NaN and infinities are allowed in them (they are not
used).

MDF 4 layout
------------
Every channel of every channel group is a column. A group's master channel is a column too and
must be the ``time_s`` column (a time master, unit ``s``); all groups must share one identical
time base. A channel's unit attribute, where not empty, must be a spelling of the table's unit.

References
----------
``shared/MEASUREMENT_FORMAT.md``, "Test-bench measurement format, version 1".
"""

from __future__ import annotations

from hmt_mj.io.measurement.channels import CHANNELS, ChannelSpec, output_si_name
from hmt_mj.io.measurement.description import FORMAT_ID, InitialState, Rig, RunDescription
from hmt_mj.io.measurement.readers import UnknownColumnWarning, load_run
from hmt_mj.io.measurement.run import FORMS, MeasuredRun
from hmt_mj.io.measurement.writers import save_run

__all__ = [
    "CHANNELS",
    "FORMAT_ID",
    "FORMS",
    "ChannelSpec",
    "InitialState",
    "MeasuredRun",
    "Rig",
    "RunDescription",
    "UnknownColumnWarning",
    "load_run",
    "output_si_name",
    "save_run",
]
