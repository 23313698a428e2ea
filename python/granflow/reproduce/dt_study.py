"""Bulk speed against error of the time step (docs/dt-study.md): the paper's
scene at dt = t_c/N for N = 10, 20, 50, 100, 200 on a dilute and a dense
case, the change of tau*_xy, tau*_yy and coordination against the finest dt,
next to the cost.

Run: ``python -m granflow.reproduce dt --out docs``.
"""

from __future__ import annotations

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


def study() -> dict:
    data = {}
    for label, phi, s, strain in CASES:
        for n in FRACTIONS:
            try:
                data[(label, n)] = run_point(phi, s, strain, n)
            except Exception as e:  # a blow-up at coarse dt is a result too
                data[(label, n)] = {"error": str(e)}
    return data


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
            hi, lo = 0.0, 0.0
            for k in KEYS:
                d = abs(r[k]["mean"] - ref[k]["mean"]) / abs(ref[k]["mean"])
                band = 2 * math.hypot(r[k]["std_err"], ref[k]["std_err"]) / abs(ref[k]["mean"])
                hi, lo = max(hi, d + band), max(lo, d - band)
            out[(label, n)] = "outside" if lo > TOLERANCE else "within" if hi < TOLERANCE else "undecided"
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
    v = verdicts(data)
    for n in FRACTIONS[:-1]:
        if all(v[(label, n)] == "within" for label, *_ in CASES):
            return n
    return None


def _threads() -> str:
    """The engine's thread count as set for this run (rayon's default is one per core)."""
    n = os.environ.get("RAYON_NUM_THREADS")
    return f"RAYON_NUM_THREADS={n}" if n else "one thread per core"


def write_all(out: str) -> None:
    data = study()
    resolved = resolved_changes(data)
    band = resolution(data)
    L = [
        "# Bulk speed against error of the time step",
        "",
        f"Generated by `python -m granflow.reproduce dt --out docs` on {_machine()}, {_threads()}.",
        "",
        "The paper's scene (box 10 D, linear law K = 1e4 N/m, C = 0.52, S = 0.01) at "
        "dt = t_c/N, t_c the linear binary contact time of the mean pair. Each row is a "
        "separate run from the same initial packing; the change against N = 200 is "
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
    n_rec = recommendation(data)
    L += [
        f"## Recommendation at {TOLERANCE:.0%}",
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
    L += [""]
    if n_rec is not None:
        L += [
            f"**Recommended: dt = t_c/{n_rec}** (`run.dt = {{ contact_time_fraction = {n_rec} }}`), "
            f"within {TOLERANCE:.0%} of t_c/200 in every case, at {n_rec / 50:.2f} times the cost "
            "of the paper's t_c/50.",
            "",
        ]
    else:
        outside = sorted({n for (label, n), x in v.items() if x == "outside"})
        L += [
            f"**No dt cheaper than the finest is shown within {TOLERANCE:.0%} in every case, so "
            "no cheaper dt is recommended in general and the paper's t_c/50 stays the default.** "
            + (
                "Shown outside 1 %: N = " + ", ".join(map(str, outside)) + " (in the cases marked). "
                if outside
                else ""
            )
            + "Shown within 1 %: "
            + shown_within(v)
            + ". A case-specific dt can be chosen with `run.dt = { contact_time_fraction = N }`.",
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
