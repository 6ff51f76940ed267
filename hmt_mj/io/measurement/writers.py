"""Writers of the three data-file forms and :func:`save_run`.

SI channels go back to file units (r/min, bar, N·m) exactly (:func:`~.channels._to_file_units`),
valve commands are written as integers, unknown columns as they are; each file is written to a
temporary name and renamed into place.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from hmt_mj.errors import InputError
from hmt_mj.io.measurement.channels import (
    _BY_SI,
    _MDF_UNIT_OUT,
    ChannelSpec,
    _suffix,
    _to_file_units,
)
from hmt_mj.io.measurement.description import FORMAT_ID, _description_doc
from hmt_mj.io.measurement.run import FORMS, Form, MeasuredRun, _fmt, _import_asammdf, _split_path

__all__ = ["save_run"]


def _file_columns(run: MeasuredRun) -> Iterator[tuple[str, ChannelSpec | None, NDArray[Any]]]:
    for si_name, a in run.channels.items():
        spec = _BY_SI[si_name]
        values: NDArray[Any] = _to_file_units(a, spec.factor)
        if not np.isfinite(values).all():
            i = int(np.argmax(~np.isfinite(values)))
            raise InputError(
                f"save_run: run {run.name!r}: channel {si_name!r}: {_fmt(a[i])} {spec.si_unit} "
                f"at row {i + 1} overflows in {spec.file_unit}"
            )
        if spec.valve:
            values = values.astype(np.uint8)
        yield spec.column, spec, values
    for n, a in run.unknown_columns.items():
        yield n, None, a


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    # The temporary name keeps the real suffix: asammdf replaces any other suffix by .mf4.
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.tmp", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _write_csv(run: MeasuredRun, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    cols = list(_file_columns(run))
    table = pa.table({n: v for n, _s, v in cols})
    buf = io.BytesIO()
    buf.write((",".join(n for n, _s, _v in cols) + "\n").encode("utf-8"))
    pacsv.write_csv(table, buf, pacsv.WriteOptions(include_header=False, quoting_style="none"))
    path.write_bytes(buf.getvalue())


def _write_parquet(run: MeasuredRun, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({n: v for n, _s, v in _file_columns(run)})
    pq.write_table(table, path)


def _write_mf4(run: MeasuredRun, path: Path) -> None:
    asammdf = _import_asammdf()
    cols = list(_file_columns(run))
    t = run.time_s
    signals = [
        asammdf.Signal(
            np.ascontiguousarray(v),
            t,
            name=n,
            unit=_MDF_UNIT_OUT[_suffix(s)] if s is not None else "",
            comment=s.meaning if s is not None else "not in the measurement format",
            master_metadata=("time_s", 1),
        )
        for n, s, v in cols
        if n != "time_s"
    ]
    if not signals:
        raise InputError(f"{path}: an MDF 4 run needs at least one channel besides time_s")
    mdf = asammdf.MDF(version="4.10")
    try:
        mdf.append(signals, comment=f"{FORMAT_ID} run {run.name}", common_timebase=True)
        written = Path(mdf.save(str(path), overwrite=True))
        if written.resolve() != path.resolve():
            raise RuntimeError(f"asammdf wrote {written} instead of {path}")
    finally:
        mdf.close()


_WRITERS: dict[str, Callable[[MeasuredRun, Path], None]] = {
    "csv": _write_csv,
    "parquet": _write_parquet,
    "mf4": _write_mf4,
}


def save_run(
    run: MeasuredRun, path: str | os.PathLike[str], form: Form = "csv"
) -> tuple[Path, Path]:
    """Write a run in the measurement format (file-edge units), plus its ``NAME.json``.

    SI channels are converted back to r/min, bar, N·m; valve commands are written as integers;
    unknown columns are written as they are. Each file is written to a temporary name and then
    renamed into place.

    For a run that was loaded from a file, :func:`load_run` of the result returns identical
    arrays, in every form. For SI values made in memory, a converted channel comes back within
    1 ulp: not every double in Pa is ``x * BAR_TO_PA`` for a double ``x`` in bar.

    Parameters
    ----------
    run : MeasuredRun
        The run to write.
    path : str or PathLike
        Stem of the files, or the ``.json``, or the data file of the chosen form.
    form : {"csv", "parquet", "mf4"}
        Data-file form.

    Returns
    -------
    (Path, Path)
        The JSON path and the data path.

    Raises
    ------
    InputError
        For an unknown form, a suffix that contradicts it, or when a data file of another form
        already exists for the stem (the run would become ambiguous).
    """
    if form not in FORMS:
        raise InputError(f"save_run: form {form!r} is unknown; use one of {', '.join(FORMS)}")
    if not isinstance(run, MeasuredRun):
        raise InputError(f"save_run: run must be a MeasuredRun, got {type(run).__name__}")
    stem, named = _split_path(path)
    if named is not None and named not in ("json", form):
        raise InputError(f"save_run: {path}: suffix .{named} contradicts form {form!r}")
    others = [f for f in FORMS if f != form and stem.with_name(f"{stem.name}.{f}").exists()]
    if others:
        raise InputError(
            f"save_run: {stem}.{others[0]} exists; writing {stem.name}.{form} would make the "
            "run ambiguous"
        )
    json_path = stem.with_name(stem.name + ".json")
    data_path = stem.with_name(f"{stem.name}.{form}")
    writer = _WRITERS[form]
    _atomic_write(data_path, lambda p: writer(run, p))
    text = json.dumps(_description_doc(run.description), indent=2, ensure_ascii=False) + "\n"
    _atomic_write(json_path, lambda p: p.write_text(text, encoding="utf-8"))
    return json_path, data_path
