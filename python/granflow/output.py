"""Reading the output of ``granflow run`` (DESIGN.md §2.4).

A run directory holds ``summary.json`` and ``run.h5``. The HDF5 layout
(``format_version`` 1)::

    /                      attributes: format_version (1), granflow_version,
                           case_name, case_toml, source, summary_json
    /series/<name>         1-D datasets, one entry per sample: step, time,
                           strain, tau_xx, tau_yy, tau_zz, tau_xy,
                           tau_{xx,yy,zz,xy}_kinetic, tau_{xx,yy,zz,xy}_contact,
                           coordination, contacts, mean_overlap_over_d,
                           max_overlap_over_d, fluctuation_energy
                           (stresses dimensionless, tau / (rho D^2 gdot^2))
    /snapshots/0000, ...   attributes step, time, strain, offset; datasets
                           position (N x 3, m), velocity (N x 3, m/s),
                           radius (N, m)

``Simulation.series()`` returns the same names as the ``series`` group.

Example::

    run = granflow.read_run("out/")
    run.summary["tau_xy"]["mean"], run.series["tau_xy"][-1]

h5py is needed only here and is imported on first use
(``pip install h5py``).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Union

import numpy as np

__all__ = ["Run", "read_run", "SERIES_KEYS", "FORMAT_VERSION", "HDF5_NAME", "SUMMARY_NAME"]

#: The HDF5 layout version this reader understands.
FORMAT_VERSION = 1
#: File names inside a run directory.
HDF5_NAME = "run.h5"
SUMMARY_NAME = "summary.json"

#: Names of the ``series`` datasets (and of ``Simulation.series()``).
SERIES_KEYS = (
    "step",
    "time",
    "strain",
    "tau_xx",
    "tau_yy",
    "tau_zz",
    "tau_xy",
    "tau_xx_kinetic",
    "tau_yy_kinetic",
    "tau_zz_kinetic",
    "tau_xy_kinetic",
    "tau_xx_contact",
    "tau_yy_contact",
    "tau_zz_contact",
    "tau_xy_contact",
    "contacts",
    "coordination",
    "mean_overlap_over_d",
    "max_overlap_over_d",
    "fluctuation_energy",
)

_SNAPSHOT_ATTRS = ("step", "time", "strain", "offset")
_SNAPSHOT_DATASETS = ("position", "velocity", "radius")


def _h5py():
    try:
        import h5py
    except ImportError as e:  # pragma: no cover - depends on the environment
        raise ImportError(
            "granflow.read_run needs h5py to read run.h5: pip install h5py"
        ) from e
    return h5py


@dataclass
class Run:
    """One run read from disk (:func:`read_run`)."""

    path: str
    """The HDF5 file read."""
    summary: Dict[str, Any]
    """``summary.json`` (or the file's ``summary_json`` attribute when it is missing)."""
    series: Dict[str, np.ndarray]
    """The time series, keyed as :data:`SERIES_KEYS`."""
    case_toml: str
    """The effective case file of the run."""
    snapshots: List[Dict[str, Any]] = field(default_factory=list)
    """Particle snapshots, in order: dicts with step, time, strain, offset,
    position (N x 3), velocity (N x 3), radius (N)."""
    attrs: Dict[str, Any] = field(default_factory=dict)
    """All root attributes of the HDF5 file (format_version, granflow_version,
    case_name, case_toml, source, summary_json, ...)."""

    @property
    def name(self) -> Optional[str]:
        """The case name."""
        return self.attrs.get("case_name")

    def __repr__(self) -> str:
        n = len(self.series.get("step", ()))
        return (
            f"Run(path={self.path!r}, case_name={self.name!r}, samples={n}, "
            f"snapshots={len(self.snapshots)})"
        )


def _plain(value: Any) -> Any:
    """An HDF5 attribute as a plain Python value (str, int, float, list)."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "SO" and value.ndim == 0:
            return _plain(value.item())
        return value
    if isinstance(value, np.generic):
        return value.item()
    return value


def _locate(path: Union[str, os.PathLike]) -> "tuple[str, str]":
    """(run.h5, summary.json) for a run directory or its HDF5 file."""
    p = os.fspath(path)
    if os.path.isdir(p):
        h5 = os.path.join(p, HDF5_NAME)
        directory = p
    else:
        h5 = p
        directory = os.path.dirname(p) or "."
    if not os.path.exists(h5):
        raise FileNotFoundError(2, "No such file or directory", h5)
    return h5, os.path.join(directory, SUMMARY_NAME)


def read_run(path: Union[str, os.PathLike]) -> Run:
    """Read a run directory (or its ``run.h5``) and the ``summary.json`` next to it.

    Raises:
        FileNotFoundError: no ``run.h5`` at ``path``.
        ValueError: the file is not readable HDF5 (truncated or corrupted),
            its ``format_version`` is not one this reader knows, or a required
            group is missing.
        ImportError: h5py is not installed.
    """
    h5py = _h5py()
    h5, summary_path = _locate(path)
    try:
        handle = h5py.File(h5, "r")
    except FileNotFoundError:
        raise
    except OSError as e:
        raise ValueError(f"{h5}: not a readable HDF5 file (truncated or corrupted?): {e}") from e
    with handle as f:
        attrs = {k: _plain(v) for k, v in f.attrs.items()}
        version = attrs.get("format_version")
        if version != FORMAT_VERSION:
            raise ValueError(
                f"{h5}: format_version {version!r} is not supported "
                f"(this reader knows {FORMAT_VERSION})"
            )
        if "series" not in f:
            raise ValueError(f"{h5}: no `series` group")
        group = f["series"]
        # In the documented order, then any extra datasets (h5py lists names sorted).
        names = [k for k in SERIES_KEYS if k in group] + sorted(set(group) - set(SERIES_KEYS))
        series = {k: np.asarray(group[k][()]) for k in names}
        snapshots = []
        if "snapshots" in f:
            group = f["snapshots"]
            for key in sorted(group.keys()):
                g = group[key]
                snap: Dict[str, Any] = {
                    a: _plain(g.attrs[a]) for a in _SNAPSHOT_ATTRS if a in g.attrs
                }
                for d in _SNAPSHOT_DATASETS:
                    if d in g:
                        snap[d] = np.asarray(g[d][()])
                snapshots.append(snap)
    if os.path.exists(summary_path):
        with open(summary_path, encoding="utf-8") as fh:
            summary = json.load(fh)
    elif attrs.get("summary_json"):
        summary = json.loads(attrs["summary_json"])
    else:
        summary = {}
    return Run(
        path=h5,
        summary=summary,
        series=series,
        case_toml=attrs.get("case_toml", ""),
        snapshots=snapshots,
        attrs=attrs,
    )
