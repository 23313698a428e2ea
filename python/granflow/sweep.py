"""Sweeps from Python: :func:`sweep` runs ``granflow sweep`` (the same Rust
code, GIL released) and :func:`read_sweep` reads its table (docs/sweeps.md).

Example::

    table = granflow.sweep("configs/ji-shen-2006/sweep-quick.toml", out="/tmp/quick")
    table[table.status == "completed"][["solid_fraction", "shear_rate", "tau_xy", "tau_xy_err"]]

Both return a :class:`pandas.DataFrame` (columns in the order of
``results.json``) when pandas is installed, otherwise a list of dicts, one per
case.
"""

from __future__ import annotations

import json
import os
from typing import Any, Dict, List, Optional, Union

from . import _native

PathLike = Union[str, "os.PathLike[str]"]


def _table(path: PathLike) -> Any:
    with open(path, encoding="utf-8") as f:
        data = json.load(f)
    rows: List[Dict[str, Any]] = data["rows"]
    try:
        import pandas as pd
    except ImportError:
        return rows
    return pd.DataFrame(rows, columns=data["columns"])


def read_sweep(dir: PathLike) -> Any:
    """The results table of the sweep in directory ``dir`` (its
    ``results.json``; a path to the file itself is accepted too): one row
    per case with the grid values, ``status``, ``error``, every
    ``summary.json`` field flattened (``tau_xy``, ``tau_xy_err``, ...) and
    ``case_dir`` (relative to ``dir``)."""
    path = os.fspath(dir)
    if os.path.isdir(path):
        path = os.path.join(path, "results.json")
    return _table(path)


def sweep(
    path: PathLike,
    out: Optional[PathLike] = None,
    jobs: Optional[int] = None,
    quiet: bool = True,
) -> Any:
    """Run the sweep file ``path`` like ``granflow sweep PATH [--out OUT]
    [--jobs JOBS]``: every case is validated first (a bad sweep raises
    :class:`granflow.ParameterError` naming the key), the unfinished cases run
    ``jobs`` at a time (default: all cores), finished ones are reused. Failed
    cases are rows with ``status == "failed"`` and their ``error``, not
    exceptions. ``quiet=False`` draws the progress line on a terminal and
    prints failed cases on stderr. Returns the results table (see
    :func:`read_sweep`)."""
    results = _native.sweep(
        os.fspath(path),
        None if out is None else os.fspath(out),
        jobs,
        quiet,
    )
    return _table(results)
