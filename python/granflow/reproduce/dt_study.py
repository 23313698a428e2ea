"""Bulk speed against error of the time step (docs/dt-study.md): the paper's
scene at dt = t_c/N for N = 10, 20, 50, 100, 200 on a dilute and a dense
case, the change of tau*_xy, tau*_yy and coordination against the finest dt,
next to the cost.

Run: ``python -m granflow.reproduce dt --out docs``.
"""

from __future__ import annotations

import json
import math
import os
import time
from typing import Optional

from .collisions import _machine
from .validation import base_case

FRACTIONS = [10, 20, 50, 100, 200]
CASES = [
    # (label, phi, S, strain)
    # At S = 0.01, strains 300 and 240: the 2-sigma bands of the
    # differences were ~2 % and ~2.8 % at strains 30 and 15, which left
    # every dt undecided; the band falls as 1/sqrt(strain), to ~0.7 %.
    ("dilute", 0.4, 0.01, 300.0),
    ("dense", 0.62, 0.01, 240.0),
    # At S = 0.1 a unit of strain takes 10 times fewer steps: long enough
    # runs to resolve changes of 1 % (standard errors ~0.3 %; the dilute
    # case ~0.2 % at strain 500, whose 2-sigma band of the differences at
    # strain 200, ~1 %, left every dt undecided).
    ("dilute, fast", 0.4, 0.1, 500.0),
    ("dense, fast", 0.62, 0.1, 200.0),
]
# Largest change against the finest dt that a recommended dt may cause.
TOLERANCE = 0.01
KEYS = ["tau_xy", "tau_yy", "coordination"]


def run_point(phi: float, s: float, strain: float, n: int) -> dict:
    import granflow

    case = base_case(phi, s, strain)
    case["run"]["dt"] = {"contact_time_fraction": n}
    # As in the paper's sweep: long dense runs at S = 0.1 meet rare overlaps
    # above half a radius with the soft linear law.
    case["run"]["max_overlap_over_radius"] = 1.0
    t0 = time.perf_counter()
    sim = granflow.Simulation.from_dict(case)
    sim.run()
    out = sim.summary()
    out["_wall"] = time.perf_counter() - t0
    return out


def _run_task(task: tuple) -> tuple:
    label, phi, s, strain, n = task
    try:
        return (label, n), _kept(run_point(phi, s, strain, n))
    except Exception as e:  # a blow-up at coarse dt is a result too
        return (label, n), {"error": str(e)}


def _kept(summary: dict) -> dict:
    """The fields of a run's summary that the page uses (also saved as JSON)."""
    out = {k: {"mean": summary[k]["mean"], "std_err": summary[k]["std_err"]} for k in KEYS}
    for k in ("steps", "_wall", "particle_steps_per_second"):
        out[k] = summary[k]
    return out


def study(jobs: int = 1) -> dict:
    """Every (case, N) run, `jobs` at a time (separate processes)."""
    tasks = [(label, phi, s, strain, n) for label, phi, s, strain in CASES for n in FRACTIONS]
    if jobs <= 1:
        return dict(map(_run_task, tasks))
    from concurrent.futures import ProcessPoolExecutor

    with ProcessPoolExecutor(max_workers=jobs) as pool:
        return dict(pool.map(_run_task, tasks))


def save_data(data: dict, path: str, origin: str) -> None:
    """The runs' summaries and where they ran, as JSON (`--data` rewrites
    the page from them)."""
    rows = [{"case": label, "n": n, **r} for (label, n), r in data.items()]
    with open(path, "w") as f:
        json.dump({"origin": origin, "runs": rows}, f, indent=1)


def load_data(path: str) -> tuple:
    """(data, origin) as written by `save_data`."""
    with open(path) as f:
        saved = json.load(f)
    return {(r.pop("case"), r.pop("n")): r for r in saved["runs"]}, saved["origin"]


def resolved_changes(data: dict) -> list[str]:
    """Changes against N = 200 larger than 2 sigma of their statistical error."""
    found = []
    for label, *_ in CASES:
        ref = data[(label, FRACTIONS[-1])]
        if "error" in ref:
            continue
        for n in FRACTIONS[:-1]:
            r = data[(label, n)]
            if "error" in r:
                found.append(f"{label}, N = {n}: the run failed")
                continue
            for k in KEYS:
                diff = r[k]["mean"] - ref[k]["mean"]
                noise = 2 * math.hypot(r[k]["std_err"], ref[k]["std_err"])
                if abs(diff) > noise:
                    found.append(f"{label}, N = {n}: {k} {diff / ref[k]['mean']:+.1%}")
    return found


def resolution(data: dict) -> float:
    """The median 2-sigma relative error of the differences (the resolution)."""
    bands = []
    for label, *_ in CASES:
        ref = data[(label, FRACTIONS[-1])]
        if "error" in ref:
            continue
        for n in FRACTIONS[:-1]:
            r = data[(label, n)]
            if "error" in r:
                continue
            for k in KEYS:
                bands.append(2 * math.hypot(r[k]["std_err"], ref[k]["std_err"]) / abs(ref[k]["mean"]))
    bands.sort()
    return bands[len(bands) // 2] if bands else float("nan")


def _verdict(changes: list) -> str:
    """From (|relative change|, 2-sigma band) of every quantity: "outside"
    when some change exceeds TOLERANCE even narrowed by its band, "within"
    when every one stays below it even widened, else "undecided"."""
    lo = max(d - band for d, band in changes)
    hi = max(d + band for d, band in changes)
    return "outside" if lo > TOLERANCE else "within" if hi < TOLERANCE else "undecided"


def _cheapest_within(v: dict, ns: list) -> Optional[int]:
    """The first N of `ns` whose verdict in `v` is "within" in every case, or None."""
    for n in ns:
        if all(v[(label, n)] == "within" for label, *_ in CASES):
            return n
    return None


def verdicts(data: dict) -> dict:
    """Per (case, N < 200): "within" when every change against N = 200 is
    below TOLERANCE even widened by its 2-sigma band, "outside" when some
    change exceeds TOLERANCE even narrowed by it, else "undecided"."""
    out = {}
    for label, *_ in CASES:
        ref = data[(label, FRACTIONS[-1])]
        for n in FRACTIONS[:-1]:
            r = data[(label, n)]
            if "error" in ref or "error" in r:
                out[(label, n)] = "failed"
                continue
            out[(label, n)] = _verdict(
                [
                    (
                        abs(r[k]["mean"] - ref[k]["mean"]) / abs(ref[k]["mean"]),
                        2 * math.hypot(r[k]["std_err"], ref[k]["std_err"]) / abs(ref[k]["mean"]),
                    )
                    for k in KEYS
                ]
            )
    return out


def shown_within(v: dict) -> str:
    """Per case, the N shown "within" (every one named: a coarser N can be
    shown within where a finer one is undecided)."""
    parts = []
    for label, *_ in CASES:
        ns = [n for n in FRACTIONS[:-1] if v.get((label, n)) == "within"]
        parts.append(f"{label}: N = " + ", ".join(map(str, ns)) if ns else f"{label}: none")
    return "; ".join(parts)


def chance_note(data: dict) -> str:
    """How many of the comparisons a 2-sigma band leaves outside by chance."""
    m = sum(
        1
        for label, *_ in CASES
        for n in FRACTIONS[:-1]
        if "error" not in data[(label, n)] and "error" not in data[(label, FRACTIONS[-1])]
    ) * len(KEYS)
    return (
        f"Of {m} comparisons, about {0.05 * m:.0f} cross a 2-sigma band by chance alone "
        "(5 % each), so a single resolved change at one N and none at the coarser ones is "
        "weak evidence."
    )


def recommendation(data: dict) -> Optional[int]:
    """The cheapest N shown "within" in every case, or None."""
    return _cheapest_within(verdicts(data), FRACTIONS[:-1])


# A first-order fit is rejected when its chi-square has a p-value below
# this (12 fits: about 0.1 rejected by chance when the model holds).
MODEL_P_MIN = 0.01


def chi2_sf(x: float, dof: int) -> float:
    """P(chi-square with `dof` degrees of freedom > x), for integer dof >= 1:
    Q(1) = erfc(sqrt(x/2)), Q(2) = exp(-x/2), and
    Q(k+2) = Q(k) + (x/2)^(k/2) exp(-x/2) / Gamma(k/2 + 1)."""
    if x <= 0:
        return 1.0
    k = 2 - dof % 2
    q = math.erfc(math.sqrt(x / 2)) if k == 1 else math.exp(-x / 2)
    while k < dof:
        q += math.exp((k / 2) * math.log(x / 2) - x / 2 - math.lgamma(k / 2 + 1))
        k += 2
    return min(q, 1.0)


def fit_first_order(points: list) -> dict:
    """Weighted least squares of `y = a + b / N` over `points` = [(N, y,
    sigma_y)]: `a` is the dt -> 0 limit, `b / (a N)` the relative error at
    dt = t_c/N (velocity Verlet with a velocity-dependent force is first
    order in dt; the binary restitution error is about 4/N,
    docs/collision-speed-vs-error.md). The covariance is scaled by
    chi^2/dof when that exceeds 1 (Birge ratio); `p` is the chi-square
    p-value of the fit (dof = len(points) - 2)."""
    w = [1 / e**2 for _, _, e in points]
    x = [1 / n for n, _, _ in points]
    y = [v for _, v, _ in points]
    S, Sx, Sy = sum(w), sum(wi * xi for wi, xi in zip(w, x)), sum(wi * yi for wi, yi in zip(w, y))
    Sxx = sum(wi * xi * xi for wi, xi in zip(w, x))
    Sxy = sum(wi * xi * yi for wi, xi, yi in zip(w, x, y))
    D = S * Sxx - Sx * Sx
    a, b = (Sxx * Sy - Sx * Sxy) / D, (S * Sxy - Sx * Sy) / D
    chi2 = sum(wi * (yi - a - b * xi) ** 2 for wi, xi, yi in zip(w, x, y))
    dof = len(points) - 2
    scale = max(1.0, chi2 / dof)
    return {
        "a": a,
        "b": b,
        "var_a": Sxx / D * scale,
        "var_b": S / D * scale,
        "cov_ab": -Sx / D * scale,
        "chi2": chi2,
        "dof": dof,
        "p": chi2_sf(chi2, dof),
    }


def fit_error(f: dict, n: int) -> tuple:
    """The fitted relative error `e = b / (a N)` at dt = t_c/N and its
    standard error (first-order propagation of the fit covariance)."""
    a, b = f["a"], f["b"]
    e = b / (a * n)
    de_db, de_da = 1 / (a * n), -b / (a * a * n)
    var = de_db**2 * f["var_b"] + de_da**2 * f["var_a"] + 2 * de_db * de_da * f["cov_ab"]
    return e, math.sqrt(max(var, 0.0))


def fits(data: dict) -> dict:
    """Per (case, key), the first-order fit over every N of the case, or
    None when a run failed or has no error estimate."""
    out = {}
    for label, *_ in CASES:
        runs = [data[(label, n)] for n in FRACTIONS]
        for k in KEYS:
            if any("error" in r or not r[k]["std_err"] > 0 for r in runs):
                out[(label, k)] = None
                continue
            pts = [(n, r[k]["mean"], r[k]["std_err"]) for n, r in zip(FRACTIONS, runs)]
            out[(label, k)] = fit_first_order(pts)
    return out


def fit_verdicts(data: dict) -> dict:
    """Per (case, N), from the first-order fits: "within" when every fitted
    error |e| + 2 sigma_e is below TOLERANCE, "outside" when some |e| -
    2 sigma_e exceeds it, "undecided" otherwise; "model rejected" for
    every N of a case whose fit of some quantity has p < MODEL_P_MIN, and
    "failed" when a run failed."""
    f = fits(data)
    out = {}
    for label, *_ in CASES:
        fs = [f[(label, k)] for k in KEYS]
        for n in FRACTIONS:
            if any(x is None for x in fs):
                out[(label, n)] = "failed"
            elif any(x["p"] < MODEL_P_MIN for x in fs):
                out[(label, n)] = "model rejected"
            else:
                errs = [fit_error(x, n) for x in fs]
                out[(label, n)] = _verdict([(abs(e), 2 * se) for e, se in errs])
    return out


def fit_recommendation(data: dict) -> Optional[int]:
    """The cheapest N whose fitted error is shown within TOLERANCE in
    every case, or None."""
    return _cheapest_within(fit_verdicts(data), FRACTIONS)


def _threads() -> str:
    """The engine's thread count as set for this run (rayon's default is one per core)."""
    n = os.environ.get("RAYON_NUM_THREADS")
    return f"RAYON_NUM_THREADS={n}" if n else "one thread per core"


def write_all(out: str, jobs: int = 1, data_path: Optional[str] = None) -> None:
    """Run the study (`jobs` runs at a time) or, with `data_path`, read the
    runs of an earlier one; write dt-study.md and dt-study.json to `out`."""
    if data_path:
        data, origin = load_data(data_path)
    else:
        data = study(jobs)
        origin = f"on {_machine()}, {_threads()}, {jobs} run{'s' if jobs > 1 else ''} at a time"
    save_data(data, os.path.join(out, "dt-study.json"), origin)
    resolved = resolved_changes(data)
    band = resolution(data)
    L = [
        "# Bulk speed against error of the time step",
        "",
        f"Generated by `python -m granflow.reproduce dt --out docs` {origin}; the runs' "
        "summaries are in `dt-study.json` (`--data docs/dt-study.json` rewrites this page "
        "from them without running).",
        "",
        "The paper's scene (box 10 D, linear law K = 1e4 N/m, C = 0.52, S as given per "
        "case) at dt = t_c/N, t_c the linear binary contact time of the mean pair. Each row "
        "is a separate run from the same initial packing; the change against N = 200 is "
        "compared with the statistical error of the difference (2 sigma of the two "
        "block-averaging errors combined): a change inside that band is not "
        "resolved by these run lengths.",
        "",
    ]
    for label, phi, s, strain in CASES:
        ref = data[(label, FRACTIONS[-1])]
        L += [
            f"## {label}: phi = {phi}, S = {s}, strain {strain:g}",
            "",
            "| N = t_c/dt | " + " | ".join(f"{k} (change vs N=200)" for k in KEYS) + " | steps | wall (s) | particle-steps/s |",
            "|---|" + "---|" * (len(KEYS) + 3),
        ]
        if "error" in ref:
            L += [f"The reference run (N = {FRACTIONS[-1]}) failed: {ref['error'][:200]}", ""]
            continue
        for n in FRACTIONS:
            r = data[(label, n)]
            if "error" in r:
                L.append(f"| {n} | failed: {r['error'][:120]} |" + " |" * (len(KEYS) + 2))
                continue
            cells = []
            for k in KEYS:
                d = (r[k]["mean"] - ref[k]["mean"]) / ref[k]["mean"]
                noise = 2 * math.hypot(r[k]["std_err"], ref[k]["std_err"]) / abs(ref[k]["mean"])
                cells.append(f"{r[k]['mean']:.4g} ({d:+.2%} ± {noise:.2%})")
            L.append(
                f"| {n} | " + " | ".join(cells) + f" | {r['steps']} | {r['_wall']:.1f} | {r['particle_steps_per_second']:.3g} |"
            )
        L.append("")
    L += [
        "## What this shows, and what it does not",
        "",
        f"The statistical resolution of these runs is about {band:.1%} (median 2-sigma band of "
        "the differences). Changes resolved beyond it: "
        + ("; ".join(resolved) if resolved else "none")
        + ". "
        + chance_note(data),
        "",
    ]
    v = verdicts(data)
    n_rec = _cheapest_within(v, FRACTIONS[:-1])
    L += [
        f"## Against N = 200, run by run ({TOLERANCE:.0%})",
        "",
        f"Per case and dt: **within** when every change against N = 200 stays below "
        f"{TOLERANCE:.0%} even widened by its 2-sigma band (shown by the data), **outside** "
        f"when some change exceeds {TOLERANCE:.0%} even narrowed by it, **undecided** otherwise "
        "(the run lengths do not resolve it).",
        "",
        "| case | " + " | ".join(f"N = {n}" for n in FRACTIONS[:-1]) + " |",
        "|---|" + "---|" * (len(FRACTIONS) - 1),
    ]
    for label, *_ in CASES:
        L.append(f"| {label} | " + " | ".join(v[(label, n)] for n in FRACTIONS[:-1]) + " |")
    L += [
        "",
        f"Shown within {TOLERANCE:.0%} this way: " + shown_within(v) + "; the cheapest N within in "
        "every case: " + (f"N = {n_rec}." if n_rec is not None else "none."),
        "",
    ]
    f = fits(data)
    fv = fit_verdicts(data)
    n_fit = _cheapest_within(fv, FRACTIONS)
    L += [
        "## The error itself: a first-order fit over every N",
        "",
        "Each quantity of a case, fitted over all five runs by weighted least squares as "
        "`y = a + b / N` (`a` the dt -> 0 limit; velocity Verlet with a velocity-dependent "
        "force is first order in dt), gives the error at each N as `b / (a N)` with a "
        "standard error from the fit's covariance (scaled by chi^2/dof when above 1). Five "
        "independent runs resolve the slope far better than one difference of two runs. "
        f"The model is checked by the fit's chi-square (3 degrees of freedom): a case whose "
        f"fit of some quantity has p < {MODEL_P_MIN} is marked **model rejected**. The "
        "fitted errors rest on the model: with 3 degrees of freedom the check catches a gross "
        "departure (a jump of several standard errors at one N), not a small curvature in "
        "1/N; the binary collisions follow the same first order (restitution error about "
        "4/N over N = 10-200, docs/collision-speed-vs-error.md).",
        "",
        "| case | quantity | a (dt -> 0) | error at N = "
        + ", ".join(map(str, FRACTIONS))
        + " (± 1 sigma) | chi^2 (p) |",
        "|---|---|---|---|---|",
    ]
    for label, *_ in CASES:
        for k in KEYS:
            x = f[(label, k)]
            if x is None:
                L.append(f"| {label} | {k} | a run failed | | |")
                continue
            errs = ", ".join(
                "{:+.2%} ± {:.2%}".format(*fit_error(x, n)) for n in FRACTIONS
            )
            L.append(f"| {label} | {k} | {x['a']:.4g} | {errs} | {x['chi2']:.2f} ({x['p']:.2f}) |")
    L += [
        "",
        f"Verdicts at {TOLERANCE:.0%} from the fit (within: |e| + 2 sigma below it for every "
        "quantity; outside: |e| - 2 sigma above it for one):",
        "",
        "| case | " + " | ".join(f"N = {n}" for n in FRACTIONS) + " |",
        "|---|" + "---|" * len(FRACTIONS),
    ]
    for label, *_ in CASES:
        L.append(f"| {label} | " + " | ".join(fv[(label, n)] for n in FRACTIONS) + " |")
    L += ["", f"## Recommendation at {TOLERANCE:.0%}", ""]
    if n_fit is not None:
        L += [
            f"**Recommended: dt = t_c/{n_fit}** (`run.dt = {{ contact_time_fraction = {n_fit} }}`): "
            f"the cheapest dt whose fitted error is shown below {TOLERANCE:.0%} in all four "
            f"cases, at {n_fit / 50:.2f} times the cost of the paper's t_c/50"
            + (" (the default)" if n_fit == 50 else "")
            + ". The cheapest dt shown within per case: "
            + "; ".join(
                f"{label}: t_c/{min(n for n in FRACTIONS if fv[(label, n)] == 'within')}"
                for label, *_ in CASES
                if any(fv[(label, n)] == "within" for n in FRACTIONS)
            )
            + ".",
            "",
        ]
    else:
        L += [
            f"**No dt is shown within {TOLERANCE:.0%} in every case by the fit"
            + (f" (the run-by-run comparison: t_c/{n_rec})" if n_rec is not None else "")
            + ", so no dt is recommended in general and the paper's t_c/50 stays the "
            "default.** A case-specific dt can be chosen with "
            "`run.dt = { contact_time_fraction = N }`.",
            "",
        ]
    L += [
        "For reference, the binary-collision study (docs/collision-speed-vs-error.md) "
        "gives the restitution of the linear law off by about 4/N (0.8 % at N = 50, 2 % at "
        "N = 20).",
        "",
    ]
    with open(os.path.join(out, "dt-study.md"), "w") as f:
        f.write("\n".join(L))
    print("\n".join(L))
