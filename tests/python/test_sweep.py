"""granflow.sweep / granflow.read_sweep (docs/sweeps.md) and the sweep figures
of ``python -m granflow.reproduce shear``. The sweep cases are tiny (box 4 D,
strain 0.2)."""

import json
import math
import os

import pytest

import granflow

HERE = os.path.dirname(os.path.abspath(__file__))
BASE = os.path.join(HERE, "..", "fixtures", "cases", "good", "linear-small.toml")

TINY = """
base = "{base}"
name = "py-tiny"
[grid]
"flow.solid_fraction" = [0.5, 0.6]
"flow.shear_rate" = [0.1]
[set]
"run.strain" = 0.2
"output.snapshots" = 0
"""


def records(table):
    """A list of dicts from a DataFrame or a list of dicts (NaN as None)."""
    if hasattr(table, "to_dict"):
        rows = table.to_dict("records")
    else:
        rows = table
    return [
        {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()}
        for r in rows
    ]


def write_sweep(tmp_path, text):
    p = tmp_path / "sweep.toml"
    p.write_text(text.format(base=os.path.abspath(BASE).replace("\\", "/")))
    return p


def test_sweep_returns_one_row_per_case_and_read_sweep_agrees(tmp_path):
    path = write_sweep(tmp_path, TINY)
    out = tmp_path / "out"
    table = granflow.sweep(path, out=out, jobs=2)
    rows = records(table)
    assert [r["flow.solid_fraction"] for r in rows] == [0.5, 0.6]
    for r in rows:
        assert r["status"] == "completed"
        assert r["error"] is None
        assert r["case_id"].startswith("linear-small__solid_fraction=")
        for field in (
            "tau_xy",
            "tau_xy_err",
            "tau_yy",
            "tau_yy_err",
            "coordination",
            "coordination_err",
            "inertial_number",
            "bulk_friction",
            "contact_duration_over_tc",
            "law_name",
            "steps",
            "wall_seconds",
            "particle_steps_per_second",
            "threads",
            "case_dir",
        ):
            assert field in r, field
        assert r["tau_xy"] > 0
        assert r["threads"] == 1
        summary = json.loads((out / r["case_dir"] / "summary.json").read_text())
        assert r["tau_xy"] == summary["tau_xy"]["mean"]
        assert r["tau_xy_err"] == summary["tau_xy"]["std_err"]
    assert records(granflow.read_sweep(out)) == rows
    assert records(granflow.read_sweep(out / "results.json")) == rows
    # A rerun reuses the finished cases.
    mtimes = [os.path.getmtime(out / r["case_dir"] / "summary.json") for r in rows]
    again = records(granflow.sweep(str(path), out=str(out)))
    assert again == rows
    assert mtimes == [os.path.getmtime(out / r["case_dir"] / "summary.json") for r in rows]


def test_a_bad_sweep_raises_parameter_error_naming_the_key(tmp_path):
    path = write_sweep(tmp_path, TINY.replace('"flow.shear_rate"', '"flow.shearrate"'))
    with pytest.raises(granflow.ParameterError, match=r'`grid\."flow\.shearrate"`: unknown case key'):
        granflow.sweep(path, out=tmp_path / "out")
    assert not (tmp_path / "out").exists()
    with pytest.raises(ValueError):
        granflow.sweep(path, out=tmp_path / "out", jobs=0)


def synthetic_results(path):
    """A results.json of 3 laws x 2 solid fractions x 2 shear rates with
    made-up values of the right shape."""
    laws = [
        ("linear", dict(law_name="linear", law_alpha=1.0, law_beta=0.0)),
        ("hertz-quarter", dict(law_name="hertz", law_alpha=1.5, law_beta=0.25)),
        ("hertz-half", dict(law_name="hertz", law_alpha=1.5, law_beta=0.5)),
    ]
    rows = []
    for k, (stem, law) in enumerate(laws):
        for phi in (0.4, 0.6):
            for s in (0.01, 0.1):
                tau_yy = (1 + 10 * phi) * (1 + k * 0.1) / s**0.5
                row = dict(
                    case_id=f"{stem}__solid_fraction={phi}__shear_rate={s}",
                    base=f"{stem}.toml",
                    status="completed",
                    error=None,
                    solid_fraction=phi,
                    shear_rate=s,
                    tau_xy=0.3 * tau_yy,
                    tau_xy_err=0.01 * tau_yy,
                    tau_yy=tau_yy,
                    tau_yy_err=0.02 * tau_yy,
                    coordination=phi * 5 * (1 + s),
                    coordination_err=0.05,
                    contact_duration_over_tc=1.0 + phi / s**0.2,
                    contact_duration_over_tc_err=0.02,
                    inertial_number=math.sqrt(phi / tau_yy),
                    inertial_number_err=0.001,
                    bulk_friction=0.3,
                    bulk_friction_err=0.01,
                    case_dir="cases/x",
                    **law,
                )
                rows.append(row)
    # A failed case is left out of the figures.
    rows.append(dict(rows[0], status="failed", error="no convergence", tau_xy=None))
    columns = list(rows[0])
    path.write_text(json.dumps({"sweep": "synthetic", "columns": columns, "rows": rows}))
    return path


def test_the_shear_figures_are_drawn_from_a_results_file(tmp_path):
    pytest.importorskip("matplotlib")
    from granflow.reproduce.__main__ import main

    results = synthetic_results(tmp_path / "results.json")
    out = tmp_path / "docs"
    assert main(["shear", "--results", str(results), "--out", str(out)]) == 0
    names = sorted(os.listdir(out / "figures"))
    assert names == [
        "ji-shen-2006-fig3-linear.png",
        "ji-shen-2006-fig4-hertz-quarter.png",
        "ji-shen-2006-fig5-hertz-half.png",
        "ji-shen-2006-fig6-friction.png",
        "ji-shen-2006-fig7-concentration.png",
    ]
    for n in names:
        with open(out / "figures" / n, "rb") as f:
            assert f.read(8) == b"\x89PNG\r\n\x1a\n"
    table = (out / "ji-shen-2006-tables.md").read_text()
    # tau ratios: (1 + 0.1 k) by construction.
    assert "| 0.4 | 0.01 | 1.100 ± " in table
    assert table.count("\n| 0.") == 4


REPLAY = """
base = "{base}"
name = "py-replay"
[grid]
"flow.solid_fraction" = [0.5, 0.6]
"flow.shear_rate" = [0.1]
[set]
"run.strain" = 12.0
"run.sample_strain" = 0.005
"output.snapshots" = 0
"""


def test_run_length_replay_stops_where_the_run_itself_stops(tmp_path):
    """The replay of run.target_relative_error on a fixed-strain sweep
    (python -m granflow.reproduce run-length) finds the strain at which a run
    with the target set really stops."""
    import subprocess
    import shutil

    from granflow.reproduce import run_length

    path = write_sweep(tmp_path, REPLAY)
    out = tmp_path / "out"
    granflow.sweep(path, out=out, jobs=2)
    target = 0.05
    rows = run_length.collect(str(out), [target])
    assert len(rows) == 2
    page = run_length.page(rows, [target], "out", granflow.STOP_MIN_STEADY_SAMPLES)
    assert "| 5% | all laws | 2 |" in page
    exe = shutil.which("granflow") or os.path.join(HERE, "..", "..", "target", "release", "granflow")
    assert os.path.exists(exe), "build the CLI first: cargo build --release -p granflow-cli"
    stopped = 0
    for r in rows:
        run_dir = tmp_path / f"run-{r['phi']}"
        subprocess.run(
            [exe, "run", BASE, "--out", str(run_dir), "--quiet",
             "--set", f"flow.solid_fraction={r['phi']}", "--set", "flow.shear_rate=0.1",
             "--set", "run.strain=12.0", "--set", "run.sample_strain=0.005",
             "--set", "output.snapshots=0", "--set", f"run.target_relative_error={target}"],
            check=True, capture_output=True,
        )
        with open(run_dir / "summary.json", encoding="utf-8") as f:
            s = json.load(f)
        stop = r["stops"][target]
        if stop is None:
            assert not s["stopped_at_target_error"]
            assert s["steps"] == r["total_steps"]
        else:
            stopped += 1
            assert s["stopped_at_target_error"]
            assert s["steps"] == stop["steps"], (s["steps"], stop)
            assert s["tau_xy"] == stop["estimate"]["tau_xy"]
    assert stopped >= 1, "neither case reached the target: the test checks nothing"
