"""``mm-drake export DIR --format csv|parquet|mat``: a run's log.npz in other tools' formats.

Every format gets one table of the N samples. CSV and Parquet have one column per scalar:
a key of shape (N,) is the column ``key``, a key of shape (N, k) the columns ``key[0]`` ..
``key[k-1]`` (SI units, listed in the run's summary.json under ``log_units``; Parquet carries
each column's unit in its field metadata). MAT keeps the arrays as they are, plus a ``units``
struct, via ``scipy.io.savemat``.
"""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import numpy as np

from mm_drake.run import load_run, log_units

FORMATS = ("csv", "parquet", "mat")


def columns(log: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """One (N,) column per scalar of ``log``: ``key`` or ``key[i]``, in the log's key order."""
    table = {}
    for key, value in log.items():
        if value.ndim == 1:
            table[key] = value
        else:
            flat = value.reshape(len(value), -1)
            for i in range(flat.shape[1]):
                table[f"{key}[{i}]"] = flat[:, i]
    return table


def _unit_of(column: str, units: dict[str, str]) -> str:
    return units.get(column.split("[", 1)[0], "unknown")


def _write_csv(path: Path, table: dict[str, np.ndarray]) -> None:
    names = list(table)
    data = np.column_stack([table[name].astype(float) for name in names])
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(names)
        writer.writerows(data.tolist())


def _write_parquet(path: Path, table: dict[str, np.ndarray], units: dict[str, str]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    fields = [
        pa.field(name, pa.float64(), metadata={"unit": _unit_of(name, units)}) for name in table
    ]
    arrays = [pa.array(value.astype(float)) for value in table.values()]
    pq.write_table(pa.Table.from_arrays(arrays, schema=pa.schema(fields)), path)


def _write_mat(path: Path, log: dict[str, np.ndarray], units: dict[str, str]) -> None:
    from scipy.io import savemat

    with open(path, "wb") as stream:
        savemat(stream, {**log, "units": units}, do_compression=True, oned_as="column")


def export_run(run_dir: Path, fmt: str = "csv") -> Path:
    """Writes ``run_dir/log.<fmt>`` from ``run_dir/log.npz``; returns its path.

    Raises:
      ValueError: for an unknown format, ``parquet`` without pyarrow installed, or a folder
        that is not one run's (``run.load_run``: a missing, corrupt or mixed file named).
    """
    if fmt not in FORMATS:
        raise ValueError(f"format = {fmt!r}: must be one of {FORMATS}")
    if fmt == "parquet" and importlib.util.find_spec("pyarrow") is None:
        raise ValueError(
            "format = 'parquet' needs pyarrow: pip install 'mm_drake[parquet]' (or pyarrow)"
        )
    run_dir = Path(run_dir)
    _, _, log, meta = load_run(run_dir)
    units = meta.get("units") or log_units(log)
    path = run_dir / f"log.{fmt}"
    temporary = path.with_name(f".{path.name}.partial")
    try:
        if fmt == "csv":
            _write_csv(temporary, columns(log))
        elif fmt == "parquet":
            _write_parquet(temporary, columns(log), units)
        else:
            _write_mat(temporary, log, units)
        temporary.replace(path)
    finally:
        temporary.unlink(missing_ok=True)
    return path
