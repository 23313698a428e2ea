"""granflow: DEM simulation of granular flow with interchangeable contact laws.

The two-body collision lab of Ji & Shen (2006)::

    >>> import granflow
    >>> r = granflow.collide(law="linear", k=1e4, c=0.52, diameter=0.01, density=1000, v0=0.6)
    >>> round(r.restitution, 3)
    0.599
    >>> cal = granflow.calibrate(law="hertz", k=1e6, beta=0.25, restitution=0.6,
    ...                          diameter=0.01, density=1000)
    >>> round(cal.c, 2)
    5.81

Law options are the same everywhere (Python, CLI, TOML): ``law`` ("linear",
"hertz", "power"), ``k``, ``c`` (or ``a`` or ``restitution``), ``alpha``,
``beta``, ``young``/``poisson``, ``mass_eff`` or ``diameter``/``density``, and
``tension`` ("allowed" or "clamped"). SI units throughout.

Errors: bad parameters raise :class:`ParameterError` (a ``ValueError``) whose
message names the parameter; targets that no parameter value reaches raise
:class:`UnreachableError` (a ``ValueError``); a solver that fails on valid input
raises :class:`NoConvergenceError` (a ``RuntimeError``). All derive from
:class:`GranflowError`.

The sheared box (paper section "Granular flow dynamics") from a case file, a
TOML string or a dict with the same tables::

    sim = granflow.Simulation.from_file("case.toml", set={"flow.solid_fraction": 0.5})
    sim.run(strain=1.0)          # GIL released; Ctrl-C stops cleanly
    sim.positions, sim.contacts  # numpy arrays
    sim.summary()["tau_xy"]      # the fields of summary.json
    sim.series()["tau_xy"]       # the time series, as in run.h5

A bad case raises :class:`ParameterError` with the message of the CLI
(``file:line:col: `key`: ...``); :func:`read_run` reads the output of
``granflow run``.

Sweeps (docs/sweeps.md): :func:`sweep` runs ``granflow sweep`` on a sweep
file and :func:`read_sweep` reads its results table (a pandas DataFrame when
pandas is installed, else a list of dicts).
"""

from ._native import (
    Calibration,
    CollisionResult,
    GranflowError,
    NoConvergenceError,
    NotSupportedError,
    ParameterError,
    STOP_MIN_STEADY_SAMPLES,
    Simulation,
    UnreachableError,
    __version__,
    block_average,
    bridges_ice,
    calibrate,
    collide,
    contact_time,
    hertz_stiffness,
    linear_damping,
    mser5,
    ramirez_series,
    ramirez_v_star,
    rayleigh_time,
    sphere_mass,
    steady_stress,
)
from .output import Run, read_run
from .sweep import read_sweep, sweep

__all__ = [
    "Calibration",
    "CollisionResult",
    "GranflowError",
    "NoConvergenceError",
    "NotSupportedError",
    "ParameterError",
    "Run",
    "STOP_MIN_STEADY_SAMPLES",
    "Simulation",
    "UnreachableError",
    "__version__",
    "block_average",
    "bridges_ice",
    "calibrate",
    "collide",
    "contact_time",
    "hertz_stiffness",
    "linear_damping",
    "mser5",
    "ramirez_series",
    "ramirez_v_star",
    "rayleigh_time",
    "read_run",
    "read_sweep",
    "sphere_mass",
    "steady_stress",
    "sweep",
]
