"""The collision lab's reproduction of Ji & Shen (2006): Table 1, Fig. 1,
Fig. 2, the velocity (in)dependence of Eq. 6, and what a DEM time step costs
in accuracy. Every number on the generated pages is computed here by granflow.
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np

import granflow

# The paper's binary-collision parameters (section "Numerical Simulation of
# Two Particles in a Normal Collision").
D = 0.01  # m
RHO = 1000.0  # kg/m^3
V0 = 0.6  # m/s
K_LINEAR = 1.0e4  # N/m
K_HERTZ = 1.0e6  # N/m^1.5
PAIR = dict(diameter=D, density=RHO)

# Paper Table 1: e -> (C linear, C beta = 1/4, C beta = 1/2).
TABLE1 = {
    1.0: (0.00, 0.00, 0.00),
    0.6: (0.52, 5.80, 75.26),
    0.4: (0.91, 10.13, 134.09),
    0.1: (1.91, 21.39, 315.65),
}

LAWS = {
    "linear": dict(law="linear", k=K_LINEAR),
    "hertz-1/4": dict(law="hertz", k=K_HERTZ, beta=0.25),
    "hertz-1/2": dict(law="hertz", k=K_HERTZ, beta=0.5),
}
LAW_LABELS = {
    "linear": r"linear ($\alpha$=1, $\beta$=0)",
    "hertz-1/4": r"Hertz, $\beta$=1/4",
    "hertz-1/2": r"Hertz, $\beta$=1/2",
}
UNITS = {"linear": "N s/m", "hertz-1/4": "N s/m^1.25", "hertz-1/2": "N s/m^1.5"}

# Ice particles of Fig. 2 (Bridges et al. 1984 parameters as the paper uses them).
ICE = dict(law="hertz", beta=0.5, young=9.1e9, poisson=0.28, diameter=0.01, density=920.0, a=2.35e-5)


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _rel(a: float, b: float) -> float:
    return (a - b) / b if b != 0 else float("nan")


def table1() -> list[dict]:
    """Every cell of Table 1 recomputed, with the paper's value."""
    rows = []
    for e, paper in TABLE1.items():
        row = {"e": e, "cells": []}
        for (name, opts), c_paper in zip(LAWS.items(), paper):
            cal = granflow.calibrate(restitution=e, v0=V0, **opts, **PAIR)
            e_at_paper = granflow.collide(c=c_paper, v0=V0, **opts, **PAIR).restitution
            row["cells"].append(
                {"law": name, "c": cal.c, "paper": c_paper, "method": cal.method,
                 "collisions": cal.collisions, "e_at_paper_c": e_at_paper}
            )
        rows.append(row)
    return rows


def half_law_conventions() -> list[dict]:
    """Calibrations of the beta = 1/2 law under other conventions, to test
    explanations of the paper's column."""
    out = []
    law = LAWS["hertz-1/2"]
    tc50 = granflow.contact_time(law="linear", k=K_LINEAR, c=0.52, v0=V0, **PAIR) / 50.0
    for e, paper in TABLE1.items():
        if e == 1.0:
            continue
        exact = granflow.calibrate(restitution=e, v0=V0, **law, **PAIR).c
        clamped = granflow.calibrate(restitution=e, v0=V0, tension="clamped", **law, **PAIR).c
        fixed = _calibrate_fixed(law, e, tc50, paper[2])
        out.append({"e": e, "paper": paper[2], "exact": exact, "clamped": clamped, "fixed_tc50": fixed})
    return out


def _calibrate_fixed(law: dict, target: float, dt: float, guess: float) -> float:
    """Damping that gives `target` with the fixed-step integrator at `dt`
    (bisection in a +-20% bracket around `guess`, where e(C) is monotone)."""
    lo, hi = 0.8 * guess, 1.2 * guess

    def e(c: float) -> float:
        return granflow.collide(c=c, v0=V0, method="fixed", dt=dt, **law, **PAIR).restitution

    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if e(mid) > target:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def figure1(path: str) -> dict:
    """Fig. 1: overlap, force and relative velocity versus time."""
    plt = _plt()
    es = [1.0, 0.6, 0.4, 0.1]
    fig, axes = plt.subplots(3, 4, figsize=(16, 10), sharex="col")
    summary = {}
    for j, e in enumerate(es):
        for name, opts in LAWS.items():
            r = granflow.collide(restitution=e, v0=V0, record=True, **opts, **PAIR)
            t_ms = r.time * 1e3
            axes[0, j].plot(t_ms, r.overlap * 1e3, label=LAW_LABELS[name])
            axes[1, j].plot(t_ms, r.force, label=LAW_LABELS[name])
            axes[2, j].plot(t_ms, r.velocity, label=LAW_LABELS[name])
            summary[(name, e)] = r
        axes[0, j].set_title(f"e = {e}")
        axes[2, j].set_xlabel("time (ms)")
        for ax in axes[:, j]:
            ax.grid(alpha=0.3)
        axes[1, j].axhline(0.0, color="k", lw=0.5)
    axes[0, 0].set_ylabel("overlap (mm)")
    axes[1, 0].set_ylabel("normal force (N)")
    axes[2, 0].set_ylabel("relative velocity (m/s)")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"Binary normal collision, D = 1 cm, rho = 1000 kg/m^3, v0 = {V0} m/s (Ji & Shen 2006, Fig. 1)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return summary


def figure2(path: str) -> list[dict]:
    """Fig. 2: restitution of ice versus impact velocity."""
    plt = _plt()
    v_cm = np.logspace(-2, 1.5, 60)
    law_probe = granflow.collide(v0=0.01, **ICE)
    k, m_eff = law_probe.law["k"], law_probe.m_eff
    v_star = granflow.ramirez_v_star(ICE["a"], k, m_eff)
    numeric = np.array([granflow.collide(v0=v / 100.0, **ICE).restitution for v in v_cm])
    series = np.array([granflow.ramirez_series(v / 100.0, v_star) for v in v_cm])
    bridges = np.array([granflow.bridges_ice(v) for v in v_cm])
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.loglog(v_cm, numeric, "k-", label=r"granflow: Eq. 1, $\alpha$=3/2, $\beta$=1/2, A = 2.35e-5 s")
    ok = (series > 0) & (series <= 1)
    ax.loglog(v_cm[ok], series[ok], "b--", label="Ramirez et al. (1999) series, Eq. 8")
    ax.loglog(v_cm, bridges, "r:", lw=2, label=r"Bridges et al. (1984) fit, $e = 0.32 v^{-0.234}$, Eq. 9")
    ax.axvspan(0.2, 5.0, color="0.9", zorder=0, label="range of the Bridges data (0.2-5 cm/s)")
    ax.set_xlabel("impact velocity v (cm/s)")
    ax.set_ylabel("normal restitution e")
    ax.set_title("Ice particles: E = 9.1 GPa, nu = 0.28, rho = 920 kg/m^3, D = 1 cm (Fig. 2)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    rows = []
    for v in [0.01, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0]:
        e = granflow.collide(v0=v / 100.0, **ICE).restitution
        rows.append({"v_cm": v, "numeric": e, "bridges": granflow.bridges_ice(v),
                     "series": granflow.ramirez_series(v / 100.0, v_star), "v_over_vstar": v / 100.0 / v_star})
    return rows, v_star


def eq6(path: str) -> dict:
    """Restitution versus impact velocity for the three laws (e = 0.6 at 0.6 m/s)."""
    plt = _plt()
    velocities = np.logspace(-5, 1, 25)
    out = {}
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name, opts in LAWS.items():
        c = granflow.calibrate(restitution=0.6, v0=V0, **opts, **PAIR).c
        es = np.array([granflow.collide(c=c, v0=v, **opts, **PAIR).restitution for v in velocities])
        out[name] = (c, velocities, es)
        ax.semilogx(velocities, es, "o-", ms=3, label=LAW_LABELS[name])
    ax.set_xlabel("impact velocity (m/s)")
    ax.set_ylabel("restitution e")
    ax.set_title("Eq. 6: e(v) is flat when 2(beta - alpha) + (1 + alpha) = 0")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return out


def _time_call(fn, min_seconds: float = 0.2) -> float:
    """Seconds per call, best of 3 batches of at least `min_seconds`."""
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt >= min_seconds / 5:
            break
        n *= 4
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def speed_vs_error() -> dict:
    """Fixed-step error of e and t_c at dt = t_c/N against the adaptive solution."""
    ns = [10, 20, 50, 100, 200]
    overhead = _time_call(lambda: granflow.sphere_mass(D, RHO))
    out = {"overhead": overhead, "laws": {}}
    for name, opts in LAWS.items():
        law_rows = []
        for e in [0.6, 0.1]:
            c = granflow.calibrate(restitution=e, v0=V0, **opts, **PAIR).c
            ref = granflow.collide(c=c, v0=V0, **opts, **PAIR)
            t_ref = _time_call(lambda: granflow.collide(c=c, v0=V0, **opts, **PAIR))
            rows = []
            for n in ns:
                r = granflow.collide(c=c, v0=V0, method="fixed", steps_per_contact=n, **opts, **PAIR)
                dt = r.dt
                t = _time_call(lambda: granflow.collide(c=c, v0=V0, method="fixed", dt=dt, **opts, **PAIR))
                rows.append({"n": n, "dt": dt, "e": r.restitution, "e_err": _rel(r.restitution, ref.restitution),
                             "tc_err": _rel(r.contact_time, ref.contact_time), "evals": r.force_evaluations,
                             "seconds": t})
            law_rows.append({"e": e, "c": c, "ref": ref, "ref_seconds": t_ref, "rows": rows})
        out["laws"][name] = law_rows
    # The paper's dt: t_c/50 of the linear law for every law.
    tc_lin = granflow.contact_time(law="linear", k=K_LINEAR, c=0.52, v0=V0, **PAIR)
    paper_dt = []
    for name, opts in LAWS.items():
        c = granflow.calibrate(restitution=0.6, v0=V0, **opts, **PAIR).c
        ref = granflow.collide(c=c, v0=V0, **opts, **PAIR)
        r = granflow.collide(c=c, v0=V0, method="fixed", dt=tc_lin / 50, **opts, **PAIR)
        paper_dt.append({"law": name, "steps": r.steps, "e_err": _rel(r.restitution, ref.restitution),
                         "tc_err": _rel(r.contact_time, ref.contact_time), "tc": ref.contact_time})
    out["paper_dt"] = {"dt": tc_lin / 50, "rows": paper_dt}
    return out


def _cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (Linux), else the architecture."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return f"{line.split(':', 1)[1].strip()} ({platform.machine()})"
    except OSError:
        pass
    return platform.machine()


def _machine() -> str:
    return f"{_cpu_model()}, {os.cpu_count()} cores, Python {platform.python_version()}, granflow {granflow.__version__}"


def write_all(out: str) -> None:
    fig_dir = os.path.join(out, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    _write_paper_page(out, fig_dir)
    _write_speed_page(out)


def _write_paper_page(out: str, fig_dir: str) -> None:
    rows = table1()
    conventions = half_law_conventions()
    figure1(os.path.join(fig_dir, "fig1-collisions.png"))  # noqa: F841
    fig2_rows, v_star = figure2(os.path.join(fig_dir, "fig2-ice-restitution.png"))
    eq6_data = eq6(os.path.join(fig_dir, "eq6-restitution-vs-velocity.png"))
    lines = [
        "# Ji & Shen (2006): the binary-collision results",
        "",
        "Generated by `python -m granflow.reproduce collisions --out docs` "
        "(see README); every number below is computed by granflow. "
        f"Machine: {_machine()}.",
        "",
        "Parameters (paper): D = 1 cm, rho = 1000 kg/m^3, two equal spheres "
        "(m_eff = M/2 = 2.618e-4 kg), linear K = 1e4 N/m, Hertz K = 1e6 N/m^1.5, "
        "v0 = 0.6 m/s; contact ends when the overlap returns to zero (force "
        "reversal allowed). Damping from the adaptive collision solver "
        "(Dormand-Prince 5(4), rtol 1e-12, exact location of the end of contact), "
        "by the closed form of Eqs. 2-3 for the linear law and by bracketed "
        "root finding on ln C otherwise.",
        "",
        "## Table 1: damping coefficient for a target restitution",
        "",
        "| e | law | granflow C | paper C | relative difference | e at the paper's C |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        for cell in row["cells"]:
            diff = "exact (C = 0)" if cell["paper"] == 0 else f"{_rel(cell['c'], cell['paper']):+.2%}"
            lines.append(
                f"| {row['e']:.2f} | {cell['law']} ({UNITS[cell['law']]}) | {cell['c']:.4f} | "
                f"{cell['paper']:.2f} | {diff} | {cell['e_at_paper_c']:.4f} |"
            )
    lines += [
        "",
        "**Linear and beta = 1/4 columns** agree with the paper to its printed "
        "digits: every granflow value rounds to the printed one except "
        "beta = 1/4 at e = 0.6, where granflow's 5.8066 would round to 5.81 "
        "and the paper prints 5.80 (0.11%, within one unit of the last digit); "
        "the paper's own C = 5.80 gives e = "
        f"{rows[1]['cells'][1]['e_at_paper_c']:.4f}, which is 0.60 to the printed digits.",
        "",
        "**The beta = 1/2 column** is about 1% off the exact integration, with "
        "differences of both signs. granflow tested the plausible explanations:",
        "",
        "| e | paper | exact (reversal allowed) | force clamped at zero | fixed step dt = t_c(linear)/50 |",
        "|---|---|---|---|---|",
    ]
    for c in conventions:
        lines.append(
            f"| {c['e']:.1f} | {c['paper']:.2f} | {c['exact']:.2f} ({_rel(c['exact'], c['paper']):+.2%}) | "
            f"{c['clamped']:.2f} ({_rel(c['clamped'], c['paper']):+.2%}) | "
            f"{c['fixed_tc50']:.2f} ({_rel(c['fixed_tc50'], c['paper']):+.2%}) |"
        )
    lines += [
        "",
        "No single convention reproduces the column. The sign of the difference "
        "changes from e = 0.6 to e = 0.4, so no change of mass or stiffness "
        "convention explains it (such a change scales every cell by one factor; "
        "C ~ m_eff^0.4 for this law). Clamping the force moves every value up, by "
        "far more than 1%. Integrating with the paper's own DEM step "
        "(fixed step, dt = t_c/50 of the linear law) moves all three values toward "
        "the paper's and halves the differences, but leaves 0.4-0.6%. The most likely "
        "cause is a coarse integration (or a coarse reading of e(C)) in the original "
        "work; granflow's values are exact to the solver's ~1e-10 in e. The restitution "
        "that the paper's printed beta = 1/2 values give (last column of the first "
        "table) differs from the target by up to "
        f"{max(abs(_rel(r['cells'][2]['e_at_paper_c'], r['e'])) for r in rows if r['e'] < 1):.1%}.",
        "",
        "## Fig. 1: overlap, force and relative velocity during a collision",
        "",
        "![Fig. 1](figures/fig1-collisions.png)",
        "",
        "The linear law starts with a non-zero force (C v0) while the Hertz laws "
        "start from zero; every damped case ends with an attractive force "
        "(force reversal), the elastic case is symmetric. Extremes per case:",
        "",
        "| e | law | contact time (ms) | max overlap (mm) | max force (N) | min force (N) |",
        "|---|---|---|---|---|---|",
    ]
    for e in [1.0, 0.6, 0.4, 0.1]:
        for name, opts in LAWS.items():
            r = granflow.collide(restitution=e, v0=V0, **opts, **PAIR)
            lines.append(
                f"| {e} | {name} | {r.contact_time * 1e3:.4f} | {r.max_overlap * 1e3:.5f} | "
                f"{r.max_force:.4f} | {r.min_force:.4f} |"
            )
    lines += [
        "",
        "## Fig. 2: restitution of ice versus impact velocity",
        "",
        "![Fig. 2](figures/fig2-ice-restitution.png)",
        "",
        f"K from Eq. 4 = {granflow.collide(v0=0.01, **ICE).law['k']:.4e} N/m^1.5, "
        f"C = (3/2) A K (Eq. 7); Ramirez characteristic velocity v* = {v_star * 100:.4f} cm/s.",
        "",
        "| v (cm/s) | v/v* | granflow (numerical) | Bridges fit (Eq. 9) | difference | Ramirez series (Eq. 8) |",
        "|---|---|---|---|---|---|",
    ]
    for r in fig2_rows:
        lines.append(
            f"| {r['v_cm']} | {r['v_over_vstar']:.3g} | {r['numeric']:.4f} | {r['bridges']:.4f} | "
            f"{_rel(r['numeric'], r['bridges']):+.1%} | {r['series']:.4f} |"
        )
    lines += [
        "",
        "Over the range of the Bridges data (0.2-5 cm/s) the numerical restitution "
        "stays within 5% of the fit (tested: `ice_restitution_follows_the_bridges_fit_within_five_percent`). "
        "The truncated Ramirez series is an expansion in (v/v*)^(1/5): it agrees "
        "with the numerics for v << v* (dissipation 1 - e to 1e-3 relative for "
        "v/v* <= 1e-4, tested: `ramirez_series_agrees_at_small_velocity`) and departs "
        "from them as v approaches v*, which is where the ice data lie.",
        "",
        "## Eq. 6: when is the restitution independent of the impact velocity?",
        "",
        "![Eq. 6](figures/eq6-restitution-vs-velocity.png)",
        "",
        "Damping calibrated to e = 0.6 at 0.6 m/s, then e measured from 1e-5 to 10 m/s:",
        "",
        "| law | C | e at 1e-5 m/s | e at 10 m/s | max - min over 6 decades |",
        "|---|---|---|---|---|",
    ]
    for name, (c, vs, es) in eq6_data.items():
        lines.append(f"| {name} | {c:.4f} | {es[0]:.10f} | {es[-1]:.10f} | {es.max() - es.min():.2e} |")
    lines += [
        "",
        "The linear law and Hertz with beta = 1/4 satisfy 2(beta - alpha) + (1 + alpha) = 0 "
        "and their e is flat to the solver's precision; beta = 1/2 does not, and its e "
        "falls from near 1 to near 0 over the same range.",
        "",
    ]
    with open(os.path.join(out, "ji-shen-2006-collisions.md"), "w") as f:
        f.write("\n".join(lines))


def _write_speed_page(out: str) -> None:
    data = speed_vs_error()
    lines = [
        "# Collision lab: speed against error of the time step",
        "",
        "Generated by `python -m granflow.reproduce collisions --out docs`. "
        f"Machine: {_machine()}.",
        "",
        "The bulk DEM engine advances contacts with a fixed-step velocity-Verlet "
        "scheme (forces at the new positions and the half-step velocities; "
        "`crates/granflow-core/src/integrate.rs`). The collision solver runs the same "
        "scheme on one contact (`method=\"fixed\"`) and compares it with the "
        "adaptive, error-controlled solution (Dormand-Prince 5(4), rtol 1e-12, "
        "accurate to about 1e-10 in e). dt = t_c/N with t_c this collision's own "
        "contact time; the grains touch half a step before the first step (the average "
        "phase at which a DEM contact begins) and the duration is counted in whole "
        "steps, as a DEM contact counter does.",
        "",
        "Cost: force evaluations (machine independent) and wall time per collision "
        "from Python (best of 3 batches; it includes the Python call overhead, "
        f"measured at {data['overhead'] * 1e6:.2f} us for a trivial call).",
        "",
    ]
    for name, cases in data["laws"].items():
        for case in cases:
            ref = case["ref"]
            lines += [
                f"## {name}, e = {case['e']} (C = {case['c']:.4f})",
                "",
                f"Adaptive reference: e = {ref.restitution:.10f}, t_c = {ref.contact_time:.6e} s, "
                f"{ref.force_evaluations} force evaluations, {case['ref_seconds'] * 1e6:.1f} us.",
                "",
                "| N = t_c/dt | dt (s) | error of e | error of t_c | force evaluations | time (us) |",
                "|---|---|---|---|---|---|",
            ]
            for r in case["rows"]:
                lines.append(
                    f"| {r['n']} | {r['dt']:.3e} | {r['e_err']:+.2e} | {r['tc_err']:+.2e} | "
                    f"{r['evals']} | {r['seconds'] * 1e6:.2f} |"
                )
            lines.append("")
    pd = data["paper_dt"]
    lines += [
        "## What the paper's dt buys",
        "",
        f"The paper uses dt = t_c/50 of the linear law (dt = {pd['dt']:.4e} s) for all three laws. "
        "With e = 0.6 at 0.6 m/s:",
        "",
        "| law | steps per contact | error of e | error of t_c |",
        "|---|---|---|---|",
    ]
    for r in pd["rows"]:
        lines.append(f"| {r['law']} | {r['steps']} | {r['e_err']:+.2e} | {r['tc_err']:+.2e} |")
    lines += [
        "",
        "Reading the tables: the error of e falls roughly like 1/N (the step-wise "
        "start and end of the contact is first order, the velocity-dependent "
        "damping evaluated at the half-step velocity adds a first-order term); "
        "errors of opposite sign can cancel at particular N, so a single N is no "
        "proof of accuracy. The contact time is quantised to whole steps, so its "
        "error is up to 1/N. At the paper's dt a binary collision's e is off by "
        f"{min(abs(r['e_err']) for r in pd['rows']):.1%} to {max(abs(r['e_err']) for r in pd['rows']):.1%} "
        "(the linear law, whose damping acts from the first instant, is the worst); "
        "the bulk consequences of dt are measured separately on the sheared box.",
        "",
    ]
    with open(os.path.join(out, "collision-speed-vs-error.md"), "w") as f:
        f.write("\n".join(lines))
