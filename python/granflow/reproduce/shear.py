"""The sheared-box figures of Ji & Shen (2006), drawn from a sweep's results.

* Figs. 3, 4, 5 (one per contact law: linear, Hertz beta = 1/4, Hertz
  beta = 1/2): dimensionless shear stress tau*_xy, normal stress tau*_yy,
  coordination number and mean contact duration over t_c against the
  dimensionless shear rate S, one curve per solid fraction, log-log, with the
  standard errors as error bars.
* Fig. 6: bulk friction tau_xy / tau_yy against the inertial number I, and
* Fig. 7: solid fraction against I, both grouped by shear rate as the paper
  does (one panel per law).
* A markdown table of the ratios nonlinear / linear per (phi, S) point for
  tau*_xy, tau*_yy, coordination and contact duration.

Input: the ``results.json`` of ``granflow sweep configs/ji-shen-2006/sweep.toml``
(docs/sweeps.md)::

    python -m granflow.reproduce shear --results sweeps/ji-shen-2006/results.json --out docs

writes ``docs/figures/ji-shen-2006-fig{3,4,5,6,7}-*.png`` and
``docs/ji-shen-2006-tables.md``.
"""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict

# The three laws of the paper: key, title, figure number, file tag.
LAWS = [
    ("linear", r"linear ($\alpha$ = 1, $\beta$ = 0)", 3, "linear"),
    ("hertz-1/4", r"Hertz ($\alpha$ = 3/2, $\beta$ = 1/4)", 4, "hertz-quarter"),
    ("hertz-1/2", r"Hertz ($\alpha$ = 3/2, $\beta$ = 1/2)", 5, "hertz-half"),
]
LAW_TITLES = {k: t for k, t, _, _ in LAWS}

# The four panels of Figs. 3-5: column, axis label.
PANELS = [
    ("tau_xy", r"$\tau^*_{xy}$"),
    ("tau_yy", r"$\tau^*_{yy}$"),
    ("coordination", "coordination number"),
    ("contact_duration_over_tc", r"mean contact duration / $t_c$"),
]

# Quantities of the ratio table: column, heading.
RATIOS = [
    ("tau_xy", "tau*_xy"),
    ("tau_yy", "tau*_yy"),
    ("coordination", "Z"),
    ("contact_duration_over_tc", "t_contact"),
]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def load_rows(results) -> list[dict]:
    """The rows of a sweep's ``results.json`` (a path, a loaded dict, a list of
    row dicts or a pandas DataFrame)."""
    if isinstance(results, (str, os.PathLike)):
        with open(results, encoding="utf-8") as f:
            results = json.load(f)
    if isinstance(results, dict):
        results = results["rows"]
    if hasattr(results, "to_dict"):
        results = results.to_dict("records")
    return list(results)


def law_key(row: dict) -> str | None:
    """``linear``, ``hertz-1/4`` or ``hertz-1/2`` from a row's law fields
    (None for any other law)."""
    name = row.get("law_name")
    alpha = row.get("law_alpha")
    beta = row.get("law_beta")
    if name == "linear" or (alpha is not None and abs(alpha - 1.0) < 1e-12 and not beta):
        return "linear"
    if name == "hertz" or (alpha is not None and abs(alpha - 1.5) < 1e-12):
        if beta is not None and abs(beta - 0.25) < 1e-9:
            return "hertz-1/4"
        if beta is not None and abs(beta - 0.5) < 1e-9:
            return "hertz-1/2"
    return None


def _num(v) -> float:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return math.nan
    return x


def completed(rows: list[dict]) -> dict:
    """Completed rows grouped as ``{law: {(phi, S): row}}``."""
    out: dict = defaultdict(dict)
    for r in rows:
        if r.get("status") != "completed":
            continue
        law = law_key(r)
        if law is None:
            continue
        point = (round(_num(r["solid_fraction"]), 6), round(_num(r["shear_rate"]), 8))
        out[law][point] = r
    return out


def _errorbar(ax, x, y, err, **kw):
    """Error bars that stay positive on a log axis."""
    import numpy as np

    x, y, err = (np.asarray(a, dtype=float) for a in (x, y, err))
    ok = np.isfinite(x) & np.isfinite(y) & (y > 0)
    x, y, err = x[ok], y[ok], np.nan_to_num(err[ok])
    lower = np.minimum(err, 0.999 * y)
    return ax.errorbar(x, y, yerr=[lower, err], capsize=2, **kw)


def _markers():
    return ["o", "s", "^", "v", "D", "P", "X", "*", "<", ">"]


def figure_law(points: dict, law: str, fig_number: int, path: str) -> str:
    """Figs. 3-5 for one law: the four quantities against S, one curve per
    solid fraction."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(9.5, 7.5), constrained_layout=True)
    phis = sorted({p for p, _ in points})
    cmap = plt.get_cmap("viridis")
    for ax, (col, label) in zip(axes.flat, PANELS):
        for k, phi in enumerate(phis):
            rows = sorted(
                ((s, r) for (p, s), r in points.items() if p == phi), key=lambda t: t[0]
            )
            if not rows:
                continue
            s = [t[0] for t in rows]
            y = [_num(t[1].get(col)) for t in rows]
            e = [_num(t[1].get(col + "_err")) for t in rows]
            _errorbar(
                ax,
                s,
                y,
                e,
                marker=_markers()[k % 10],
                ms=4,
                lw=1,
                color=cmap(0.85 * k / max(1, len(phis) - 1)),
                label=rf"$\phi$ = {phi:g}",
            )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("S")
        ax.set_ylabel(label)
        ax.grid(True, which="both", alpha=0.25)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(f"Fig. {fig_number}: {LAW_TITLES[law]}")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def figure_inertial(by_law: dict, column: str, ylabel: str, fig_number: int, path: str, log_y: bool) -> str:
    """Figs. 6, 7: a quantity against the inertial number, one panel per law,
    grouped by shear rate."""
    plt = _plt()
    laws = [k for k, _, _, _ in LAWS if k in by_law]
    fig, axes = plt.subplots(1, len(laws), figsize=(4.2 * len(laws), 4.0), sharey=True, constrained_layout=True, squeeze=False)
    rates = sorted({s for law in laws for _, s in by_law[law]})
    cmap = plt.get_cmap("plasma")
    for ax, law in zip(axes[0], laws):
        points = by_law[law]
        for k, rate in enumerate(rates):
            rows = sorted(
                (r for (p, s), r in points.items() if s == rate), key=lambda r: _num(r.get("inertial_number"))
            )
            if not rows:
                continue
            x = [_num(r.get("inertial_number")) for r in rows]
            xe = [_num(r.get("inertial_number_err")) for r in rows]
            if column == "solid_fraction":
                y = [_num(r.get("solid_fraction")) for r in rows]
                ye = [0.0] * len(rows)
            else:
                y = [_num(r.get(column)) for r in rows]
                ye = [_num(r.get(column + "_err")) for r in rows]
            ax.errorbar(
                x,
                y,
                xerr=xe,
                yerr=ye,
                marker=_markers()[k % 10],
                ms=5,
                lw=1,
                capsize=2,
                color=cmap(k / max(1, len(rates))),
                label=f"S = {rate:.3g}",
            )
        ax.set_xscale("log")
        if log_y:
            ax.set_yscale("log")
        ax.set_xlabel("inertial number I")
        ax.set_title(LAW_TITLES[law], fontsize=10)
        ax.grid(True, which="both", alpha=0.25)
    axes[0][0].set_ylabel(ylabel)
    axes[0][0].legend(fontsize=8)
    fig.suptitle(f"Fig. {fig_number}: {ylabel} versus inertial number")
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def _ratio(a: dict, b: dict, col: str) -> tuple[float, float]:
    """a/b with its standard error (independent errors)."""
    x, y = _num(a.get(col)), _num(b.get(col))
    ex, ey = _num(a.get(col + "_err")), _num(b.get(col + "_err"))
    if not (math.isfinite(x) and math.isfinite(y)) or y == 0:
        return math.nan, math.nan
    r = x / y
    rel = math.hypot(ex / x if x and math.isfinite(ex) else 0.0, ey / y if math.isfinite(ey) else 0.0)
    return r, abs(r) * rel


def ratio_table(by_law: dict, source: str = "") -> str:
    """Markdown: nonlinear / linear per (phi, S) point."""
    lin = by_law.get("linear", {})
    lines = [
        "<!-- Generated by `python -m granflow.reproduce shear`; do not edit. -->",
        "",
        "### Nonlinear over linear, per point of the sweep",
        "",
        "Ratios of the steady-state means (± one standard error, errors taken as",
        "independent) of the Hertz laws to the linear law at the same solid",
        "fraction phi and dimensionless shear rate S: `q` = hertz-1/4 / linear",
        "(beta = 1/4, Fig. 4 over Fig. 3), `h` = hertz-1/2 / linear (beta = 1/2,",
        "Fig. 5 over Fig. 3). Blank: a case is missing or failed.",
    ]
    if source:
        lines += ["", f"Source: `{source}`."]
    head = ["phi", "S"]
    for _, name in RATIOS:
        head += [f"{name} q", f"{name} h"]
    lines += ["", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    points = sorted(set(lin) | set(by_law.get("hertz-1/4", {})) | set(by_law.get("hertz-1/2", {})))
    for point in points:
        cells = [f"{point[0]:g}", f"{point[1]:.3g}"]
        for col, _ in RATIOS:
            for law in ("hertz-1/4", "hertz-1/2"):
                other = by_law.get(law, {}).get(point)
                base = lin.get(point)
                if other is None or base is None:
                    cells.append("")
                    continue
                r, e = _ratio(other, base, col)
                cells.append("" if not math.isfinite(r) else f"{r:.3f} ± {e:.3f}")
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_all(results, out: str = "docs") -> list[str]:
    """Draw Figs. 3-7 into ``OUT/figures/`` and the ratio table into
    ``OUT/ji-shen-2006-tables.md``; returns the paths written."""
    rows = load_rows(results)
    by_law = completed(rows)
    if not by_law:
        raise ValueError("no completed case of the linear or Hertz laws in the results")
    figures = os.path.join(out, "figures")
    os.makedirs(figures, exist_ok=True)
    written = []
    for law, _, number, tag in LAWS:
        if law in by_law:
            path = os.path.join(figures, f"ji-shen-2006-fig{number}-{tag}.png")
            written.append(figure_law(by_law[law], law, number, path))
    written.append(
        figure_inertial(
            by_law,
            "bulk_friction",
            r"bulk friction $\mu = \tau_{xy} / \tau_{yy}$",
            6,
            os.path.join(figures, "ji-shen-2006-fig6-friction.png"),
            log_y=False,
        )
    )
    written.append(
        figure_inertial(
            by_law,
            "solid_fraction",
            r"solid fraction $\phi$",
            7,
            os.path.join(figures, "ji-shen-2006-fig7-concentration.png"),
            log_y=False,
        )
    )
    table = os.path.join(out, "ji-shen-2006-tables.md")
    source = str(results) if isinstance(results, (str, os.PathLike)) else ""
    with open(table, "w", encoding="utf-8") as f:
        f.write(ratio_table(by_law, source))
    written.append(table)
    for p in written:
        print(p)
    return written
