"""Type stubs of the compiled module ``granflow._native`` (pyo3).

Everything here is re-exported by :mod:`granflow`; import it from there.
SI units throughout. The physics runs with the GIL released.
"""

import os
from typing import Any, Dict, List, Literal, Mapping, Optional, Sequence, TypedDict, Union

import numpy as np
import numpy.typing as npt

__version__: str

LawName = Literal["linear", "hertz", "power"]
TensionName = Literal["allowed", "clamped"]

class LawDict(TypedDict):
    """A contact law with its parameters (the ``law`` object of the CLI's JSON)."""

    name: LawName
    k: float
    """Stiffness K (N/m^alpha)."""
    c: float
    """Damping C (N s/m^(1+beta))."""
    alpha: float
    beta: float
    tension: TensionName

class CollisionDict(TypedDict):
    """``CollisionResult.to_dict()``: the keys of ``granflow collide --json``."""

    restitution: float
    contact_time: Optional[float]
    max_overlap: float
    max_force: Optional[float]
    min_force: Optional[float]
    dissipated_energy: float
    outcome: Literal["rebound", "no_rebound"]
    steps: int
    force_evaluations: int
    v0: float
    m_eff: float
    method: Literal["adaptive", "fixed"]
    dt: Optional[float]
    law: LawDict
    calibrated_c: Optional[float]

class CalibrationDict(TypedDict):
    """``Calibration.to_dict()``: the keys of ``granflow calibrate --json``."""

    c: float
    target: float
    achieved: float
    v0: float
    method: Literal["closed_form", "root_finding"]
    collisions: int
    velocity_independent: bool
    m_eff: float
    law: LawDict

class GranflowError(Exception):
    """Base class of every error raised by granflow."""

class ParameterError(GranflowError, ValueError):
    """A parameter is invalid, missing or conflicts with another; the message names it.

    Example: ``invalid value -1 for `k`: expected a finite number > 0``.
    """

class UnreachableError(GranflowError, ValueError):
    """The parameters ask for something no solution has: a restitution no damping
    gives, or the contact time of an overdamped contact that never ends."""

class NoConvergenceError(GranflowError, RuntimeError):
    """A numerical procedure did not converge on valid input."""

class NotSupportedError(GranflowError, NotImplementedError):
    """A feature of the interface that is not implemented yet."""

class CollisionResult:
    """Result of one two-body normal collision (:func:`collide`)."""

    @property
    def outcome(self) -> Literal["rebound", "no_rebound"]:
        """``"no_rebound"`` when the contact is so damped that e < 1e-10."""
    @property
    def rebounded(self) -> bool:
        """True when the grains separated."""
    @property
    def restitution(self) -> float:
        """Coefficient of restitution ``-xdot_end / v0`` (0 without rebound)."""
    @property
    def contact_time(self) -> Optional[float]:
        """Contact duration (s); None when the grains never separate."""
    @property
    def max_overlap(self) -> float:
        """Maximum overlap (m)."""
    @property
    def max_force(self) -> float:
        """Maximum normal force (N)."""
    @property
    def min_force(self) -> float:
        """Most negative normal force (N): < 0 when the force reverses."""
    @property
    def dissipated_energy(self) -> float:
        """Energy dissipated by the damping (J), ``m_eff v0^2 (1 - e^2) / 2``."""
    @property
    def steps(self) -> int:
        """Integrator steps (accepted and rejected)."""
    @property
    def force_evaluations(self) -> int:
        """Force evaluations: the cost."""
    @property
    def v0(self) -> float:
        """Impact velocity (m/s)."""
    @property
    def m_eff(self) -> float:
        """Effective mass ``m_i m_j / (m_i + m_j)`` (kg)."""
    @property
    def method(self) -> Literal["adaptive", "fixed"]:
        """Integration method used."""
    @property
    def dt(self) -> Optional[float]:
        """Fixed time step (s); None for the adaptive method."""
    @property
    def law(self) -> LawDict:
        """The law with the damping actually used."""
    @property
    def calibrated_c(self) -> Optional[float]:
        """The damping calibrated from ``restitution``; None when C was given."""
    @property
    def time(self) -> Optional[npt.NDArray[np.float64]]:
        """Time since first contact (s), one entry per step; None unless ``record=True``.

        The adaptive series starts at the first contact (t = 0, overlap 0,
        velocity v0) and ends at separation; the fixed-step series holds the
        state after each step in contact."""
    @property
    def overlap(self) -> Optional[npt.NDArray[np.float64]]:
        """Overlap x (m); None unless ``record=True``."""
    @property
    def force(self) -> Optional[npt.NDArray[np.float64]]:
        """Normal force F (N) after the tension rule; None unless ``record=True``."""
    @property
    def velocity(self) -> Optional[npt.NDArray[np.float64]]:
        """Overlap rate xdot (m/s, positive while approaching); None unless ``record=True``."""
    def to_dict(self) -> CollisionDict:
        """A JSON-able dict with the keys of ``granflow collide --json``
        (non-finite floats become None, as in the CLI's JSON)."""
    def __repr__(self) -> str: ...

class Calibration:
    """The damping that gives a target restitution (:func:`calibrate`)."""

    @property
    def c(self) -> float:
        """Damping C (N s/m^(1+beta))."""
    @property
    def target(self) -> float:
        """Requested restitution."""
    @property
    def achieved(self) -> float:
        """Restitution the adaptive solver gives with ``c``."""
    @property
    def v0(self) -> float:
        """Impact velocity (m/s) at which the target holds."""
    @property
    def method(self) -> Literal["closed_form", "root_finding"]:
        """Closed form (linear law, Eqs. 2-3) or root finding on C."""
    @property
    def collisions(self) -> int:
        """Collisions solved by the root finding (0 for the closed form)."""
    @property
    def velocity_independent(self) -> bool:
        """True when e does not depend on v0 (paper Eq. 6: linear, Hertz beta = 1/4)."""
    @property
    def m_eff(self) -> float:
        """Effective mass (kg)."""
    @property
    def law(self) -> LawDict:
        """The law with the calibrated damping."""
    def to_dict(self) -> CalibrationDict:
        """A JSON-able dict with the keys of ``granflow calibrate --json``."""
    def __repr__(self) -> str: ...

def collide(
    *,
    law: LawName = "linear",
    k: Optional[float] = None,
    c: Optional[float] = None,
    alpha: Optional[float] = None,
    beta: Optional[float] = None,
    a: Optional[float] = None,
    restitution: Optional[float] = None,
    young: Optional[float] = None,
    poisson: Optional[float] = None,
    mass_eff: Optional[float] = None,
    diameter: Optional[float] = None,
    density: Optional[float] = None,
    v0: float,
    tension: TensionName = "allowed",
    method: Literal["adaptive", "fixed"] = "adaptive",
    rtol: float = 1e-12,
    dt: Optional[float] = None,
    steps_per_contact: Optional[float] = None,
    record: bool = False,
) -> CollisionResult:
    """Solve one two-body normal collision ``m_eff x'' = -F(x, x')`` from first
    contact (x = 0, x' = v0) to separation (paper Eq. 1, Fig. 1, Table 1).

    Args:
        law: "linear" (alpha = 1, beta = 0), "hertz" (alpha = 1.5, ``beta``
            required) or "power" (``alpha`` and ``beta`` required).
        k: stiffness K (N/m^alpha); for hertz it may instead come from
            ``young``, ``poisson`` and ``diameter`` (paper Eq. 4).
        c: damping C (N s/m^(1+beta)). At most one of ``c``, ``a``,
            ``restitution``; none means C = 0.
        alpha, beta: exponents of ``F = K x^alpha + C x^beta xdot``.
        a: dissipative time A (s) of the beta = 1/2 law, C = 1.5 A K (Eq. 7).
        restitution: target e in (0, 1]: C is calibrated at ``v0`` first.
        young, poisson: Young's modulus (Pa) and Poisson ratio (hertz only).
        mass_eff: effective mass (kg), or give ``diameter`` (m) and
            ``density`` (kg/m^3) of two equal spheres (m_eff = M / 2).
        v0: impact velocity (m/s) > 0.
        tension: "allowed" (force reversal; contact ends at zero overlap, the
            paper's convention) or "clamped" (force >= 0; ends at zero force).
        method: "adaptive" (Dormand-Prince 5(4), error-controlled) or "fixed"
            (the bulk engine's velocity-Verlet step).
        rtol: relative tolerance of the adaptive method, in [1e-14, 1e-3].
        dt: time step (s) of the fixed method.
        steps_per_contact: fixed method with dt = t_c / N, t_c the adaptive
            contact time of this collision. Give exactly one of ``dt`` and
            ``steps_per_contact`` with method "fixed", neither otherwise.
        record: keep the time series (``time``, ``overlap``, ``force``,
            ``velocity`` numpy arrays). A fixed-step record is limited to
            5,000,000 steps.

    Raises:
        ParameterError: (a ValueError) a bad, missing or conflicting
            parameter; the message names it, e.g.
            ``invalid value -1 for `k`: expected a finite number > 0``.
        UnreachableError: (a ValueError) ``steps_per_contact`` for a contact
            that never ends, or a ``restitution`` no damping gives.
        NoConvergenceError: (a RuntimeError) the solver gave up.
    """

def calibrate(
    *,
    restitution: float,
    v0: float = 0.6,
    law: LawName = "linear",
    k: Optional[float] = None,
    alpha: Optional[float] = None,
    beta: Optional[float] = None,
    young: Optional[float] = None,
    poisson: Optional[float] = None,
    mass_eff: Optional[float] = None,
    diameter: Optional[float] = None,
    density: Optional[float] = None,
    tension: TensionName = "allowed",
) -> Calibration:
    """The damping C that gives restitution ``restitution`` in (0, 1] at impact
    velocity ``v0`` (m/s), as in the paper's Table 1.

    The linear law with force reversal uses the closed form of Eqs. 2-3; every
    other law, and clamped tension, root-finds on C with the adaptive collision
    solver (restitution accurate to ~1e-10). For velocity-independent laws
    (Eq. 6: linear, Hertz beta = 1/4) the result does not depend on ``v0``.
    Law options as for :func:`collide`.

    Raises:
        ParameterError: (a ValueError) bad parameters, e.g.
            ``invalid value 1.5 for `restitution`: expected a restitution in (0, 1]``.
        UnreachableError: (a ValueError) no damping gives the target.
        NoConvergenceError: (a RuntimeError) the root finding failed.
    """

def contact_time(
    *,
    law: LawName = "linear",
    k: Optional[float] = None,
    c: Optional[float] = None,
    alpha: Optional[float] = None,
    beta: Optional[float] = None,
    a: Optional[float] = None,
    restitution: Optional[float] = None,
    young: Optional[float] = None,
    poisson: Optional[float] = None,
    mass_eff: Optional[float] = None,
    diameter: Optional[float] = None,
    density: Optional[float] = None,
    v0: float,
    tension: TensionName = "allowed",
) -> float:
    """Contact time (s) of a law at impact velocity ``v0`` (m/s), from the
    adaptive collision solver. Law options as for :func:`collide`.

    Raises:
        ParameterError: (a ValueError) bad parameters.
        UnreachableError: (a ValueError) the grains never separate (overdamped).
    """

def sphere_mass(d: float, rho: float) -> float:
    """Mass (kg) of a sphere of diameter ``d`` (m) and density ``rho`` (kg/m^3):
    ``rho pi d^3 / 6``."""

def hertz_stiffness(young: float, poisson: float, r_eff: float) -> float:
    """Hertz stiffness ``K = (4/3) E* sqrt(R*)`` (N/m^1.5) of two spheres of one
    material, ``E* = E / (2 (1 - nu^2))``; ``young`` in Pa, ``poisson`` in
    [0, 0.5), ``r_eff = R_i R_j / (R_i + R_j)`` in m (paper Eq. 4)."""

def rayleigh_time(radius: float, density: float, young: float, poisson: float) -> float:
    """Rayleigh time ``T_R = pi R / (0.16 nu + 0.88) sqrt(rho / G)`` (s),
    ``G = E / (2 (1 + nu))``."""

def linear_damping(e: float, m_eff: float, k: float) -> float:
    """Damping ``C = 2 zeta sqrt(m_eff K)`` (N s/m) of the linear law for
    restitution ``e`` in (0, 1], ``zeta = -ln e / sqrt(pi^2 + ln^2 e)``
    (paper Eqs. 2-3)."""

def ramirez_v_star(a: float, k: float, m_eff: float) -> float:
    """Characteristic velocity ``v*`` (m/s) of the Ramirez et al. (1999) series
    for ``F = K x^1.5 + 1.5 A K sqrt(x) xdot``:
    ``(v*)^(-1/5) = 1.15344 (3/2) A (K/m_eff)^(2/5)`` (paper Eq. 8)."""

def ramirez_series(v: float, v_star: float) -> float:
    """Restitution ``e = 1 + sum_k a_k (v/v*)^(k/5)`` of the Ramirez et al.
    (1999) series truncated after a_4 (paper Eq. 8); valid for ``v << v*``."""

def bridges_ice(v_cm_per_s: float) -> float:
    """Bridges et al. (1984) fit for ice, ``e = 0.32 v^-0.234`` with ``v`` in
    cm/s (paper Eq. 9), capped at 1."""

# --- the sheared box -----------------------------------------------------------

CaseDict = Mapping[str, Any]
"""A case as a dict: the tables of the TOML file (``name``, ``particles``,
``contact``, ``box``, ``flow``, ``run``, ``output``)."""

Overrides = Union[None, Mapping[str, Any], Sequence[str], str]
"""``set=``: a dict of dotted key to Python value, or ``"KEY=VALUE"`` strings
(VALUE in TOML syntax, as the CLI's ``--set``)."""

class ContactArrays(TypedDict):
    """:attr:`Simulation.contacts`: the touching pairs, M of them."""

    i: npt.NDArray[np.int64]
    """First particle of each pair, (M,)."""
    j: npt.NDArray[np.int64]
    """Second particle (i < j), (M,)."""
    overlap: npt.NDArray[np.float64]
    """Overlap ``R_i + R_j - |r_ij|`` (m), (M,)."""
    branch: npt.NDArray[np.float64]
    """Branch vector ``r_i - r_j'`` to the minimum image (m), (M, 3)."""
    force: npt.NDArray[np.float64]
    """Force on i from j (N), (M, 3)."""

class RunParametersDict(TypedDict):
    """:attr:`Simulation.parameters`: quantities derived from the case."""

    mean_diameter: float
    shear_rate_per_s: float
    dt: float
    dt_stability_limit: float
    contact_time_linear: float
    n_particles: int
    box_length: List[float]
    volume: float
    mean_pair_effective_mass: float

class EnergyDict(TypedDict):
    kinetic: float
    """``sum m v^2 / 2`` (J), laboratory frame."""
    elastic: float
    """``sum_contacts K x^(alpha+1) / (alpha + 1)`` (J)."""

class Estimate(TypedDict):
    """A steady-state mean with its block-averaging standard error (None for NaN)."""

    mean: Optional[float]
    std_err: Optional[float]

class Simulation:
    """A sheared-box DEM simulation (Lees-Edwards simple shear, paper section
    "Granular flow dynamics") built from a case.

    ``Simulation(source)`` accepts a dict (the case's tables), an
    ``os.PathLike`` (a case file), or a str: TOML text when it contains a
    newline (every valid case does), a path otherwise. ``set`` overrides
    values by dotted key (see :meth:`from_file`).

    ``step`` and ``run`` release the GIL and stop at a step boundary on
    Ctrl-C (KeyboardInterrupt), leaving a consistent state. While one thread
    runs it, other threads using the same object get a RuntimeError
    ("Already borrowed"); use one object per thread.

    Raises (construction):
        ParameterError: (a ValueError) a bad case, with the message of the
            CLI, e.g. ``case.toml:14:18: `flow.solid_fraction`: invalid value
            0.8: expected a solid fraction in (0, 0.74)``; unknown keys are
            errors.
        FileNotFoundError: (or another OSError) the case file cannot be read.
        NoConvergenceError: (a RuntimeError) the packing generator failed.
    """

    def __init__(self, source: Union[str, os.PathLike[str], CaseDict], *, set: Overrides = None) -> None: ...
    @staticmethod
    def from_file(path: Union[str, os.PathLike[str]], *, set: Overrides = None) -> Simulation:
        """Build from the case file at ``path``.

        ``set``: a dict ``{"flow.solid_fraction": 0.5}`` (Python values; a
        str is a TOML string) or a list of ``"flow.solid_fraction=0.5"``
        strings (TOML syntax; a bare word is a string)."""
    @staticmethod
    def from_toml(text: str, *, set: Overrides = None) -> Simulation:
        """Build from the TOML text of a case (named ``<string>`` in messages)."""
    @staticmethod
    def from_dict(case: CaseDict, *, set: Overrides = None) -> Simulation:
        """Build from a dict with the structure of the TOML file (named
        ``<dict>`` in messages). Values: bool, int, float, str, dict, list,
        tuple, or numpy arrays and scalars; None is an error (leave the key out)."""
    @staticmethod
    def resume(
        checkpoint: Union[str, os.PathLike[str]],
        source: Union[str, os.PathLike[str], CaseDict],
        *,
        set: Overrides = None,
    ) -> Simulation:
        """Continue the run saved in the file ``checkpoint`` (by
        :meth:`save_checkpoint` or ``granflow run``); ``source`` and ``set``
        give its case as for ``Simulation(source, set=...)`` and must be the
        case that wrote it. The resumed run continues to the bit as the
        uninterrupted one would, for any thread count.

        Raises:
            ParameterError: (a ValueError) ``cannot resume from PATH: bad
                checkpoint: ...``: truncated, corrupted, another format or
                granflow version, or written for a different case (naming
                the first differing field).
            FileNotFoundError: (or another OSError) the file cannot be read.
        """
    def save_checkpoint(self, path: Union[str, os.PathLike[str]]) -> None:
        """Save the full state to ``path`` (through ``path.partial`` and a
        rename, so ``path`` always holds a whole checkpoint)."""
    def step(self, n: int) -> None:
        """Advance ``n`` >= 0 steps (GIL released)."""
    def run(self, strain: Optional[float] = None) -> None:
        """Run until the strain ``gdot t`` reaches ``strain`` (default: the
        case's ``run.strain``); does nothing when already there. GIL released.

        Raises:
            ParameterError: ``strain`` < 0, or a case without shear.
            NoConvergenceError: the integration blew up (the message names
                the step, strain, particles and overlap).
            KeyboardInterrupt: Ctrl-C; the state stays consistent."""
    @property
    def positions(self) -> npt.NDArray[np.float64]:
        """Positions (m), (N, 3), a copy; inside the primary box [0, L)."""
    @property
    def velocities(self) -> npt.NDArray[np.float64]:
        """Velocities (m/s, laboratory frame), (N, 3), a copy."""
    @property
    def radii(self) -> npt.NDArray[np.float64]:
        """Radii (m), (N,)."""
    @property
    def masses(self) -> npt.NDArray[np.float64]:
        """Masses (kg), (N,)."""
    @property
    def contacts(self) -> ContactArrays:
        """The touching pairs with overlaps, branch vectors and forces."""
    @property
    def time(self) -> float:
        """Time ``steps * dt`` (s)."""
    @property
    def strain(self) -> float:
        """Shear strain ``gdot t``."""
    @property
    def steps(self) -> int:
        """Steps taken."""
    @property
    def n_particles(self) -> int:
        """Number of particles N."""
    @property
    def dt(self) -> float:
        """Time step (s)."""
    @property
    def shear_rate_per_s(self) -> float:
        """Shear rate gdot (1/s), ``S sqrt(K_ref / (rho D^3))``."""
    @property
    def offset(self) -> float:
        """Lees-Edwards image offset (m) in [0, Lx)."""
    @property
    def parameters(self) -> RunParametersDict:
        """Quantities derived from the case (dt, gdot, N, box, ...)."""
    @property
    def name(self) -> str:
        """The case's ``name``."""
    @property
    def source(self) -> str:
        """The case file's path, ``<string>`` or ``<dict>``."""
    @property
    def case_toml(self) -> str:
        """The effective TOML text of the case, with every override applied."""
    def momentum(self) -> tuple[float, float, float]:
        """Total momentum (kg m/s), laboratory frame."""
    def energy(self) -> EnergyDict:
        """Kinetic and elastic energy (J)."""
    def summary(self) -> Dict[str, Any]:
        """The steady-state summary so far: exactly the fields of
        ``summary.json`` (DESIGN.md 2.4): ``tau_xx`` ... ``tau_xy`` with
        ``_kinetic``/``_contact`` parts, ``coordination``,
        ``contact_duration_s``, ``contact_duration_over_tc``,
        ``inertial_number``, ``bulk_friction``, ``mean_overlap_over_d``,
        ``max_overlap_over_d`` (each an :class:`Estimate`), the inputs
        (``solid_fraction``, ``shear_rate``, ``law``, ``dt``,
        ``n_particles``, ``seed``, ...) and the cost (``steps``,
        ``wall_seconds``, ``particle_steps_per_second``, ``threads``)."""
    def series(self) -> Dict[str, npt.NDArray[Any]]:
        """The measured time series, one entry per sample, with the names of
        the ``series`` group of ``run.h5``: step, time, strain, tau_xx,
        tau_yy, tau_zz, tau_xy, their ``_kinetic`` and ``_contact`` parts,
        coordination, contacts, mean_overlap_over_d, max_overlap_over_d,
        fluctuation_energy. ``step`` is int64, the rest float64; stresses
        are dimensionless, ``tau* = tau / (rho D^2 gdot^2)``. The contact
        stress, ``contacts``, ``coordination`` and the overlaps are averages
        over the steps since the previous sample; the kinetic stress and
        ``fluctuation_energy`` are instantaneous."""
    def __repr__(self) -> str: ...

def sweep(
    path: Union[str, os.PathLike[str]],
    out: Optional[Union[str, os.PathLike[str]]] = None,
    jobs: Optional[int] = None,
    quiet: bool = True,
) -> str:
    """Run the sweep file ``path`` (``granflow sweep``, GIL released) into
    ``out`` (default ``sweeps/<sweep name>``), ``jobs`` cases at a time;
    returns the path of ``results.json``. Use :func:`granflow.sweep`, which
    returns the table."""


STOP_MIN_STEADY_SAMPLES: int
"""Steady samples a window needs before ``run.target_relative_error`` may end a run."""

def block_average(series: Sequence[float]) -> Dict[str, Any]:
    """Mean and standard error of a correlated series by fitted block
    averaging (the blocking curve fitted to exponential correlations):
    ``{"mean", "std_err", "correlation_time", "reliable"}`` (the correlation
    time in samples; reliable when the series spans at least 50 of them).
    Raises ParameterError (a ValueError) on NaN or infinite values."""

def mser5(series: Sequence[float]) -> int:
    """MSER-5 truncation point: the index of the first steady sample (0 for
    fewer than 50 samples)."""

def steady_stress(
    tau_xy: Sequence[float], tau_yy: Sequence[float], target: Optional[float] = None
) -> Dict[str, Any]:
    """The steady state of the stress series as every summary defines it:
    ``{"start", "samples", "correlation_time", "tau_xy": {"mean", "std_err"},
    "tau_yy": {...}}`` (the window starts at the later MSER-5 point of the
    two series), plus ``"reached"`` when ``target`` is given: the stopping
    rule of ``run.target_relative_error`` (at least STOP_MIN_STEADY_SAMPLES
    steady samples spanning at least 50 correlation times, both relative
    standard errors <= target)."""
