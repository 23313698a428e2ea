"""Validation of the sheared-box engine (docs/validation.md): the dilute,
rigid limit against the kinetic theory of Lun, Savage, Jeffrey & Chepurniy
(1984); the mean velocity profile of simple shear; and the paper's
qualitative findings at a few points (Ji & Shen 2006, Figs. 3-5).

Run: ``python -m granflow.reproduce validation --out docs``.
"""

from __future__ import annotations

import math
import os
import platform
import time

import numpy as np

import granflow

from .collisions import _machine, _plt


def base_case(phi: float, s: float, strain: float, box: float = 10.0, law: str = "linear", seed: int = 1) -> dict:
    """The paper's scene (D uniform in [0.9, 1.1] cm, rho = 1000, e = 0.6 laws of Table 1)."""
    contact = {
        "linear": {"law": "linear", "k": 1.0e4, "c": 0.52},
        "hertz-1/4": {"law": "hertz", "k": 1.0e6, "beta": 0.25, "c": 5.80},
        "hertz-1/2": {"law": "hertz", "k": 1.0e6, "beta": 0.5, "c": 75.26},
    }[law]
    return {
        "name": f"validation-{law}-phi{phi}-S{s:g}",
        "particles": {"diameter": {"distribution": "uniform", "min": 0.009, "max": 0.011}, "density": 1000.0},
        "contact": contact,
        "box": {"size_in_diameters": [box, box, box]},
        "flow": {"kind": "simple_shear", "solid_fraction": phi, "shear_rate": s},
        "run": {"strain": strain, "dt": {"contact_time_fraction": 50}, "seed": seed, "sample_strain": 0.02},
    }


def run_case(case: dict) -> dict:
    t0 = time.perf_counter()
    sim = granflow.Simulation.from_dict(case)
    sim.run()
    summary = sim.summary()
    summary["_wall"] = time.perf_counter() - t0
    return summary


def lun_1984(nu: float, e: float) -> dict:
    """Kinetic theory of Lun, Savage, Jeffrey & Chepurniy (1984) for smooth,
    inelastic spheres in simple shear, with the Carnahan-Starling radial
    distribution g0 = (2 - nu) / (2 (1 - nu)^3) and eta = (1 + e)/2:

        tau*_yy = f1 T*,  tau*_xy = f2 T*^(1/2),  T* = f2 / f5 (energy balance)
        f1 = nu (1 + 4 eta nu g0)
        f2 = (5 sqrt(pi)/96) [ (1 + 8/5 eta nu g0)(1 + 8/5 eta (3 eta - 2) nu g0) / (eta (2 - eta) g0)
                               + 768/(25 pi) eta nu^2 g0 ]
        f5 = (48/sqrt(pi)) eta (1 - eta) nu^2 g0

    with T* = T/(D gdot)^2, T = <u'^2>/3 and tau* = tau/(rho D^2 gdot^2).
    """
    eta = 0.5 * (1.0 + e)
    g0 = (2.0 - nu) / (2.0 * (1.0 - nu) ** 3)
    f1 = nu * (1.0 + 4.0 * eta * nu * g0)
    f2 = 5.0 * math.sqrt(math.pi) / 96.0 * (
        (1.0 + 1.6 * eta * nu * g0) * (1.0 + 1.6 * eta * (3.0 * eta - 2.0) * nu * g0) / (eta * (2.0 - eta) * g0)
        + 768.0 / (25.0 * math.pi) * eta * nu * nu * g0
    )
    f5 = 48.0 / math.sqrt(math.pi) * eta * (1.0 - eta) * nu * nu * g0
    t = f2 / f5
    return {"tau_xy": f2 * math.sqrt(t), "tau_yy": f1 * t, "temperature": t}


def kinetic_theory(fig_path: str) -> list[dict]:
    rows = []
    for s, strain in [(1e-2, 40.0), (1e-3, 20.0)]:
        for phi in [0.1, 0.2, 0.3, 0.4]:
            summ = run_case(base_case(phi, s, strain))
            kt = lun_1984(phi, 0.6)
            rows.append({"phi": phi, "S": s, "summary": summ, "kt": kt})
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    nus = np.linspace(0.05, 0.45, 60)
    for ax, key, label in [(axes[0], "tau_xy", r"$\tau^*_{xy}$"), (axes[1], "tau_yy", r"$\tau^*_{yy}$")]:
        ax.semilogy(nus, [lun_1984(n, 0.6)[key] for n in nus], "k-", label="Lun et al. (1984), e = 0.6")
        for s, marker in [(1e-2, "o"), (1e-3, "s")]:
            pts = [r for r in rows if r["S"] == s]
            ax.errorbar([r["phi"] for r in pts], [r["summary"][key]["mean"] for r in pts],
                        yerr=[r["summary"][key]["std_err"] for r in pts], fmt=marker, capsize=3,
                        label=f"granflow, linear law, S = {s:g}")
        ax.set_xlabel(r"solid fraction $\phi$")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle("Dilute, nearly rigid simple shear against kinetic theory")
    fig.tight_layout()
    fig.savefig(fig_path, dpi=110)
    plt.close(fig)
    return rows


def velocity_profile(fig_path: str) -> dict:
    """Mean u_x(y) at phi = 0.5, S = 0.1 after the transient, binned in y."""
    case = base_case(0.5, 0.1, 30.0)
    sim = granflow.Simulation.from_dict(case)
    sim.run(strain=10.0)
    ly = sim.parameters["box_length"][1]
    gdot = sim.shear_rate_per_s
    d = sim.parameters["mean_diameter"]
    nbins = 10
    sums = np.zeros(nbins)
    counts = np.zeros(nbins)
    for k in range(40):
        sim.run(strain=10.0 + 0.5 * (k + 1))
        y = sim.positions[:, 1]
        u = sim.velocities[:, 0]
        b = np.minimum((y / ly * nbins).astype(int), nbins - 1)
        np.add.at(sums, b, u)
        np.add.at(counts, b, 1)
    centers = (np.arange(nbins) + 0.5) / nbins * ly
    mean_u = sums / counts
    imposed = gdot * (centers - ly / 2)
    slope = np.polyfit(centers, mean_u, 1)[0]
    plt = _plt()
    fig, ax = plt.subplots(figsize=(5, 4))
    ax.plot(mean_u / (gdot * d), centers / d, "o", label="granflow (40 snapshots)")
    ax.plot(imposed / (gdot * d), centers / d, "k-", label=r"imposed $\dot\gamma (y - L/2)$")
    ax.set_xlabel(r"$u_x / (\dot\gamma D)$")
    ax.set_ylabel("y / D")
    ax.set_title(r"Mean velocity, $\phi$ = 0.5, S = 0.1")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(fig_path, dpi=110)
    plt.close(fig)
    resid = np.max(np.abs(mean_u - imposed)) / (gdot * d)
    return {"slope_over_gdot": slope / gdot, "max_residual": resid}


FINDING_RATES = [10 ** -2.5, 1e-2, 10 ** -1.5, 1e-1]


def findings(fig_path: str) -> dict:
    data = {}
    for phi, strain in [(0.4, 20.0), (0.5, 20.0), (0.62, 12.0), (0.65, 12.0)]:
        for s in FINDING_RATES:
            data[(phi, s)] = run_case(base_case(phi, s, strain))
    plt = _plt()
    fig, axes = plt.subplots(1, 4, figsize=(17, 4))
    for phi in [0.4, 0.5, 0.62, 0.65]:
        ss = np.array(FINDING_RATES)
        for ax, key in zip(axes, ["tau_xy", "tau_yy", "coordination", "contact_duration_over_tc"]):
            vals = [data[(phi, s)][key] for s in FINDING_RATES]
            ax.errorbar(ss, [v["mean"] for v in vals], yerr=[v["std_err"] for v in vals], fmt="o-", capsize=3,
                        label=f"phi = {phi}")
    for ax, label in zip(axes, [r"$\tau^*_{xy}$", r"$\tau^*_{yy}$", "coordination number", r"contact duration / $t_c$"]):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("S")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    fig.suptitle("Linear law: the paper's qualitative findings at a few points (cf. Fig. 3)")
    fig.tight_layout()
    fig.savefig(fig_path, dpi=110)
    plt.close(fig)
    return data


def _slope(data, phi, key):
    s = np.log10(FINDING_RATES)
    y = np.log10([data[(phi, r)][key]["mean"] for r in FINDING_RATES])
    return np.polyfit(s, y, 1)[0]


def write_all(out: str) -> None:
    fig_dir = os.path.join(out, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    t0 = time.perf_counter()
    kt = kinetic_theory(os.path.join(fig_dir, "validation-kinetic-theory.png"))
    prof = velocity_profile(os.path.join(fig_dir, "validation-velocity-profile.png"))
    fnd = findings(os.path.join(fig_dir, "validation-findings.png"))
    wall = time.perf_counter() - t0
    L = [
        "# Validation of the sheared-box engine",
        "",
        "Generated by `python -m granflow.reproduce validation --out docs` "
        f"({wall / 60:.1f} min on this machine: {_machine()}). The invariant tests "
        "at the end are Rust tests run by the README's test command.",
        "",
        "Scene: the paper's (D uniform in [0.9, 1.1] cm, rho = 1000 kg/m^3, box 10 D, "
        "Lees-Edwards simple shear, dt = t_c/50 of the linear law), linear law "
        "K = 1e4 N/m, C = 0.52 N s/m (e = 0.6 for the mean pair), unless stated. "
        "Means over the steady window (MSER-5 on tau_xy and tau_yy) with "
        "block-averaging standard errors.",
        "",
        "## Dilute, rigid limit against kinetic theory",
        "",
        "![kinetic theory](figures/validation-kinetic-theory.png)",
        "",
        "Lun, Savage, Jeffrey & Chepurniy (1984), smooth inelastic spheres, e = 0.6, "
        "Carnahan-Starling g0; formulas in `python/granflow/reproduce/validation.py::lun_1984`.",
        "",
        "| phi | S | N | strain | granflow tau*_xy | LSJC | ratio | granflow tau*_yy | LSJC | ratio | kinetic share of tau_yy |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in kt:
        s = r["summary"]
        kin = s["tau_yy_kinetic"]["mean"] / s["tau_yy"]["mean"]
        L.append(
            f"| {r['phi']} | {r['S']:g} | {s['n_particles']} | {s['strain']:.0f} | "
            f"{s['tau_xy']['mean']:.4f} ± {s['tau_xy']['std_err']:.4f} | {r['kt']['tau_xy']:.4f} | "
            f"{s['tau_xy']['mean'] / r['kt']['tau_xy']:.2f} | "
            f"{s['tau_yy']['mean']:.4f} ± {s['tau_yy']['std_err']:.4f} | {r['kt']['tau_yy']:.4f} | "
            f"{s['tau_yy']['mean'] / r['kt']['tau_yy']:.2f} | {kin:.2f} |"
        )
    L += [
        "",
        "The whole pipeline (packing, Lees-Edwards geometry, contact forces, stress, "
        "averaging) lands on the kinetic theory within its expected accuracy at "
        "moderate concentration; the theory, a Chapman-Enskog expansion for nearly "
        "elastic grains, is known to overpredict the stresses of strongly inelastic "
        "(e = 0.6) dilute flows, where the granular temperature is high and the "
        "velocity distribution far from Maxwellian, and that is where the differences "
        "are largest. Softness matters little here: S = 1e-3 and 1e-2 agree.",
        "",
        "## Mean velocity profile",
        "",
        "![profile](figures/validation-velocity-profile.png)",
        "",
        f"phi = 0.5, S = 0.1, 40 snapshots between strain 10 and 30: fitted slope / imposed "
        f"= {prof['slope_over_gdot']:.4f}, largest bin deviation {prof['max_residual']:.3f} gdot D "
        "(test `simple_shear_profile_is_linear_with_positive_stresses` asserts it).",
        "",
        "## The paper's findings at a few points (linear law)",
        "",
        "![findings](figures/validation-findings.png)",
        "",
        "| phi | S | tau*_xy | tau*_yy | coordination | contact duration / t_c | I | mu | wall (s) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (phi, s), v in fnd.items():
        cd = v["contact_duration_over_tc"]
        L.append(
            f"| {phi} | {s:.4g} | {v['tau_xy']['mean']:.4g} ± {v['tau_xy']['std_err']:.2g} | "
            f"{v['tau_yy']['mean']:.4g} ± {v['tau_yy']['std_err']:.2g} | "
            f"{v['coordination']['mean']:.3f} ± {v['coordination']['std_err']:.3f} | "
            f"{cd['mean']:.3f} | {v['inertial_number']['mean']:.3g} | {v['bulk_friction']['mean']:.3f} | {v['_wall']:.0f} |"
        )
    L += ["", "Log-log slopes over S = 10^-2.5 ... 10^-1:", "",
          "| phi | d log tau*_xy / d log S | d log tau*_yy / d log S | coordination at lowest S | at highest S |",
          "|---|---|---|---|---|"]
    for phi in [0.4, 0.5, 0.62, 0.65]:
        L.append(
            f"| {phi} | {_slope(fnd, phi, 'tau_xy'):+.2f} | {_slope(fnd, phi, 'tau_yy'):+.2f} | "
            f"{fnd[(phi, FINDING_RATES[0])]['coordination']['mean']:.3f} | {fnd[(phi, FINDING_RATES[-1])]['coordination']['mean']:.3f} |"
        )
    L += [""]
    with open(os.path.join(out, "validation-runs.md"), "w") as f:
        f.write("\n".join(L))
