"""Readers of the three data-file forms (CSV, Parquet, MDF 4) and :func:`load_run`.

Each reader returns the columns in file units; their names are checked (duplicates, unit
mismatches, ``time_s``) before any value is converted. :func:`load_run` then validates the
samples (:func:`~.run._check_samples`), converts them to SI and builds the
:class:`~.run.MeasuredRun`. A column the format does not define is kept and announced with an
:class:`UnknownColumnWarning`.
"""

from __future__ import annotations

import csv
import io
import os
import re
import warnings
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hmt_mj.errors import InputError
from hmt_mj.io.measurement.channels import _UNITS, ChannelSpec, _check_names, _suffix
from hmt_mj.io.measurement.description import _read_json
from hmt_mj.io.measurement.run import (
    FORMS,
    MeasuredRun,
    RowLabel,
    _check_samples,
    _fmt,
    _import_asammdf,
    _row_label,
    _split_path,
)

__all__ = ["UnknownColumnWarning", "load_run"]


class UnknownColumnWarning(UserWarning):
    """A data file carries a column that the measurement format does not define."""


# What counts as a number in a text cell (CSV, or Parquet/MDF text channels). Arrow's float
# parser accepts the same, after trimming blanks.
_NUMBER_RE = re.compile(
    r"\s*[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan(?:\(\w*\))?|inf(?:inity)?)\s*",
    re.IGNORECASE,
)


# --------------------------------------------------------------------------------------------
# Data files: each reader returns (names, arrays in file units, row label); names are checked
# (duplicates, unit mismatches, time_s) before any value is converted.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class _Table:
    names: list[str]
    specs: list[ChannelSpec | None]
    unknown: list[str]
    arrays: list[NDArray[np.float64]]


def _first_non_numeric(cells: Iterable[object]) -> tuple[int, object] | None:
    for i, c in enumerate(cells):
        s = c.decode("utf-8", "replace") if isinstance(c, bytes) else c
        if not isinstance(s, str) or not _NUMBER_RE.fullmatch(s):
            return i, s
    return None


def _read_csv(path: Path) -> _Table:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    label = str(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"{label}: cannot read data file ({e.strerror})") from None
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if not data.strip():
        raise InputError(f"{label}: empty file (no header, no data)")
    for blank in (b"\n\n", b"\n\r\n"):
        pos = data.rstrip(b"\r\n").find(blank)
        if pos >= 0:
            line = data.count(b"\n", 0, pos) + 2
            raise InputError(f"{label}: line {line} is empty; blank lines are not allowed")
    if data.startswith(b"#"):
        raise InputError(f"{label}: line 1 is a '#' comment line; the format allows none")
    end = data.find(b"\n")
    header_bytes = data if end < 0 else data[:end]
    try:
        header_text = header_bytes.rstrip(b"\r").decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{label}: header (line 1) is not UTF-8") from None
    names = next(csv.reader([header_text]), [])
    if len(names) == 1 and any(sep in names[0] for sep in ";\t|"):
        raise InputError(
            f"{label}: header (line 1) {names[0][:40]!r}... is not comma-separated; the format "
            "separates columns with ','"
        )
    specs, unknown = _check_names(label, names)
    if b"\n#" in data:
        line = data.count(b"\n", 0, data.index(b"\n#") + 1) + 1
        raise InputError(
            f"{label}: line {line} starts with '#' (column {names[0]!r}): '#' comment lines "
            "are not allowed"
        )
    body = data.rstrip(b"\r\n") + b"\n"
    try:
        table = pacsv.read_csv(
            io.BytesIO(body),
            read_options=pacsv.ReadOptions(column_names=names, skip_rows=1),
            parse_options=pacsv.ParseOptions(delimiter=",", ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                column_types={n: pa.float64() for n in names},
                null_values=[""],
                strings_can_be_null=True,
                quoted_strings_can_be_null=True,
            ),
        )
    except pa.ArrowInvalid as e:
        _diagnose_csv(label, body, names, str(e))
        raise AssertionError("unreachable") from None  # _diagnose_csv always raises
    row = _row_label("csv")
    arrays: list[NDArray[np.float64]] = []
    for n in names:
        col = table.column(n)
        if col.null_count:
            i = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
            raise InputError(f"{label}: column {n!r}: empty cell at {row(i)}")
        arrays.append(np.asarray(col.to_numpy(), dtype=np.float64))
    return _Table(names=names, specs=specs, unknown=unknown, arrays=arrays)


def _diagnose_csv(label: str, body: bytes, names: list[str], arrow_msg: str) -> None:
    """Locate what Arrow refused, slowly, and raise one InputError naming line and column."""
    row = _row_label("csv")
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as e:
        line_no = body.count(b"\n", 0, e.start) + 1
        line_start = body.rfind(b"\n", 0, e.start) + 1
        col = body.count(b",", line_start, e.start)
        where = f"column {names[col]!r}: " if col < len(names) else ""
        raise InputError(f"{label}: {where}line {line_no} is not valid UTF-8") from None
    reader = csv.reader(io.StringIO(text))
    next(reader, None)
    for i, cells in enumerate(reader):
        line = i + 2
        if not cells:
            raise InputError(f"{label}: line {line} is empty")
        if len(cells) != len(names):
            raise InputError(
                f"{label}: line {line} has {len(cells)} fields but the header has {len(names)}"
            )
        for name, cell in zip(names, cells, strict=True):
            if cell.strip() and not _NUMBER_RE.fullmatch(cell):
                raise InputError(f"{label}: column {name!r}: non-numeric cell {cell!r} at {row(i)}")
    m = re.search(r"column #(\d+)", arrow_msg)
    where = f"column {names[int(m.group(1))]!r}: " if m and int(m.group(1)) < len(names) else ""
    raise InputError(f"{label}: {where}cannot be parsed as numbers ({arrow_msg})")


def _read_parquet(path: Path) -> _Table:
    import pyarrow as pa
    import pyarrow.parquet as pq

    label = str(path)
    try:
        pfile = pq.ParquetFile(path)
    except (pa.ArrowException, OSError) as e:
        raise InputError(f"{label}: not a readable Parquet file ({e})") from None
    with pfile:
        names = [str(n) for n in pfile.schema_arrow.names]
        specs, unknown = _check_names(label, names)
        try:
            table = pfile.read()
        except (pa.ArrowException, OSError) as e:
            raise InputError(f"{label}: Parquet data cannot be read ({e})") from None
    row = _row_label("parquet")
    arrays: list[NDArray[np.float64]] = []
    for i_col, n in enumerate(names):
        col = table.column(i_col)
        typ = col.type
        if pa.types.is_string(typ) or pa.types.is_large_string(typ):
            cells = col.to_pylist()
            bad = _first_non_numeric(cells)
            if bad is None:
                raise InputError(
                    f"{label}: column {n!r}: stored as text ({typ}); numbers are required"
                )
            raise InputError(f"{label}: column {n!r}: non-numeric cell {bad[1]!r} at {row(bad[0])}")
        if not (pa.types.is_integer(typ) or pa.types.is_floating(typ)):
            raise InputError(f"{label}: column {n!r}: type {typ} is not numeric")
        if col.null_count:
            i = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
            raise InputError(f"{label}: column {n!r}: missing value (null) at {row(i)}")
        arrays.append(np.asarray(col.to_numpy(), dtype=np.float64))
    return _Table(names=names, specs=specs, unknown=unknown, arrays=arrays)


def _read_mf4(path: Path) -> _Table:
    asammdf = _import_asammdf()
    label = str(path)
    try:
        mdf = asammdf.MDF(str(path))
    except Exception as e:  # asammdf raises many types for a bad file
        raise InputError(f"{label}: not a readable MDF 4 file ({e})") from None
    try:
        if not str(mdf.version).startswith("4"):
            raise InputError(f"{label}: MDF version {mdf.version}; MDF 4 is required")
        names: list[str] = []
        raw: list[Any] = []
        units: list[str] = []
        time_base: NDArray[np.float64] | None = None
        time_name: str | None = None
        for gi, group in enumerate(mdf.groups):
            chans = list(group.channels)
            if not chans:
                continue
            mi = mdf.masters_db.get(gi)
            if mi is None:
                raise InputError(
                    f"{label}: channel group {gi} has no master channel; 'time_s' must be the "
                    "master (time) channel of every group"
                )
            try:
                sigs = mdf.select([(None, gi, ci) for ci in range(len(chans))])
            except Exception as e:
                raise InputError(f"{label}: channel group {gi} cannot be read ({e})") from None
            master = chans[mi]
            if master.name == "time_s" and master.sync_type != 1:
                raise InputError(
                    f"{label}: column 'time_s': master channel of group {gi} is not "
                    f"time-synchronised (sync type {master.sync_type})"
                )
            t = np.asarray(sigs[mi].timestamps, dtype=np.float64)
            if time_base is None:
                time_base, time_name = t, master.name
                names.append(master.name)
                raw.append(sigs[mi].samples)
                units.append(sigs[mi].unit or "")
            elif (
                master.name != time_name
                or t.shape != time_base.shape
                or not np.array_equal(t, time_base, equal_nan=True)
            ):
                raise InputError(
                    f"{label}: channel group {gi} (master {master.name!r}, {t.shape[0]} samples) "
                    f"is not on the time base of the first group (master {time_name!r}, "
                    f"{time_base.shape[0]} samples); all channels must share one time_s"
                )
            for ci, sig in enumerate(sigs):
                if ci == mi:
                    continue
                names.append(chans[ci].name)
                raw.append(sig)
                units.append(sig.unit or "")
        if time_base is None:
            raise InputError(f"{label}: no channels (empty data); required column 'time_s'")
        specs, unknown = _check_names(label, names)
        row = _row_label("mf4")
        arrays: list[NDArray[np.float64]] = []
        for n, spec, item, unit in zip(names, specs, raw, units, strict=True):
            if spec is not None and unit and unit not in _UNITS[_suffix(spec)][4]:
                raise InputError(
                    f"{label}: column {n!r}: channel unit {unit!r} does not match the format "
                    f"(unit {spec.file_unit})"
                )
            sig_inval = getattr(item, "invalidation_bits", None)
            samples = item.samples if hasattr(item, "samples") else item
            samples = np.asarray(samples)
            if sig_inval is not None and np.any(sig_inval):
                i = int(np.argmax(np.asarray(sig_inval)))
                raise InputError(f"{label}: column {n!r}: sample marked invalid at {row(i)}")
            arrays.append(_mdf_samples(label, n, samples, row))
        return _Table(names=names, specs=specs, unknown=unknown, arrays=arrays)
    finally:
        mdf.close()


def _mdf_samples(label: str, name: str, samples: np.ndarray, row: RowLabel) -> NDArray[np.float64]:
    if samples.ndim != 1:
        raise InputError(f"{label}: column {name!r}: array channel of shape {samples.shape}")
    kind = samples.dtype.kind
    if kind in "iuf":
        return np.asarray(samples, dtype=np.float64)
    if kind in "SUO":
        bad = _first_non_numeric(samples.tolist())
        if bad is None:
            raise InputError(
                f"{label}: column {name!r}: stored as text ({samples.dtype}); numbers are required"
            )
        raise InputError(f"{label}: column {name!r}: non-numeric cell {bad[1]!r} at {row(bad[0])}")
    raise InputError(f"{label}: column {name!r}: type {samples.dtype} is not numeric")


_READERS: dict[str, Callable[[Path], _Table]] = {
    "csv": _read_csv,
    "parquet": _read_parquet,
    "mf4": _read_mf4,
}


def load_run(path: str | os.PathLike[str]) -> MeasuredRun:
    """Read, validate and convert one measured run.

    Parameters
    ----------
    path : str or PathLike
        The run's stem (``bench/launch-15kph``), its ``.json``, or its data file. ``NAME.json``
        and exactly one of ``NAME.csv``, ``NAME.parquet``, ``NAME.mf4`` must exist.

    Returns
    -------
    MeasuredRun
        Channels in SI (see :data:`CHANNELS`), description with rig values in SI.

    Raises
    ------
    InputError
        For any file that cannot be used; the message names the file, the column or key, and
        what is wrong. Nothing is returned half-loaded.
    ImportError
        For an ``.mf4`` run when asammdf is not installed (extra ``hmt-mj[mdf]``).

    Warns
    -----
    UnknownColumnWarning
        Once per column the format does not define (kept in ``run.unknown_columns``).
    """
    stem, named = _split_path(path)
    json_path = stem.with_name(stem.name + ".json")
    if named in FORMS and not stem.with_name(f"{stem.name}.{named}").is_file():
        raise InputError(f"{stem.name}.{named}: data file not found (in {stem.parent})")
    if not json_path.is_file():
        raise InputError(f"{json_path}: description file not found")
    found = [f for f in FORMS if stem.with_name(f"{stem.name}.{f}").is_file()]
    if not found:
        tried = ", ".join(f"{stem.name}.{f}" for f in FORMS)
        raise InputError(f"{stem}: no data file found next to {json_path.name} (tried {tried})")
    if len(found) > 1:
        both = ", ".join(f"{stem.name}.{f}" for f in found)
        raise InputError(f"{stem}: ambiguous run, several data files exist: {both}; keep one")
    form = found[0]
    data_path = stem.with_name(f"{stem.name}.{form}")
    description = _read_json(json_path)
    table = _READERS[form](data_path)

    label = str(data_path)
    row = _row_label(form)
    known = [
        (spec, n, a)
        for n, spec, a in zip(table.names, table.specs, table.arrays, strict=True)
        if spec is not None
    ]
    n_rows = table.arrays[table.names.index("time_s")].shape[0]
    for n, a in zip(table.names, table.arrays, strict=True):
        if a.shape[0] != n_rows:
            raise InputError(f"{label}: column {n!r}: {a.shape[0]} samples, time_s has {n_rows}")
    _check_samples(
        label=label,
        columns=known,
        row=row,
        sample_rate_hz=description.sample_rate_hz,
        rate_label=str(json_path),
        si=False,
    )
    channels: dict[str, NDArray[np.float64]] = {}
    for spec, n, a in known:
        with np.errstate(over="ignore"):
            si = a * spec.factor if spec.factor != 1.0 else a
        over = ~np.isfinite(si)
        if over.any():
            i = int(np.argmax(over))
            raise InputError(
                f"{label}: column {n!r}: {_fmt(a[i])} {spec.file_unit} at {row(i)} overflows "
                f"when converted to {spec.si_unit}"
            )
        channels[spec.si_name] = si
    unknown = {
        n: a for n, a, s in zip(table.names, table.arrays, table.specs, strict=True) if s is None
    }
    run = MeasuredRun(
        name=stem.name,
        description=description,
        channels=channels,
        unknown_columns=unknown,
        json_path=json_path,
        data_path=data_path,
    )
    for n in table.unknown:
        warnings.warn(
            f"{label}: column {n!r} is not in the measurement format; kept in "
            "run.unknown_columns and ignored",
            UnknownColumnWarning,
            stacklevel=2,
        )
    return run
