"""Numeric CSV files with a fixed header, read with errors that name the line and column."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def read_numeric_csv(
    path: str | Path,
    columns: tuple[str, ...],
    error: type[Exception],
    *,
    optional: tuple[str, ...] = (),
    min_rows: int = 1,
) -> tuple[list[str], np.ndarray]:
    """Rows (N, len(header)) of a CSV whose header is ``columns`` followed by any prefix of
    ``optional``; the first column must increase strictly. Raises ``error`` naming the file,
    the line and the column of the first problem."""
    path = Path(path)
    try:
        fh = path.open(newline="")
    except OSError as e:
        raise error(f"{path}: cannot open ({e.strerror})") from None
    with fh:
        reader = csv.reader(fh)
        header = [h.strip() for h in next(reader, [])]
        extra = header[len(columns) :]
        if header[: len(columns)] != list(columns) or extra != list(optional[: len(extra)]):
            opt = "".join(f"[,{c}]" for c in optional)
            raise error(
                f"{path}: line 1 must be the header {','.join(columns)}{opt}, "
                f"got {','.join(header) or 'nothing'}"
            )
        rows: list[list[float]] = []
        for lineno, row in enumerate(reader, start=2):
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise error(f"{path}: line {lineno} has {len(row)} fields, expected {len(header)}")
            vals = []
            for col, cell in zip(header, row):
                try:
                    v = float(cell)
                except ValueError:
                    raise error(
                        f"{path}: line {lineno}, column {col}: {cell!r} is not a number"
                    ) from None
                if not np.isfinite(v):
                    raise error(f"{path}: line {lineno}, column {col}: not finite")
                vals.append(v)
            if rows and vals[0] <= rows[-1][0]:
                raise error(
                    f"{path}: line {lineno}, column {header[0]}: times must increase "
                    f"({vals[0]:g} after {rows[-1][0]:g})"
                )
            rows.append(vals)
    if len(rows) < min_rows:
        raise error(f"{path}: needs at least {min_rows} rows after the header, got {len(rows)}")
    return header, np.array(rows)
