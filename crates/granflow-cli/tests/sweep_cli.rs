//! End-to-end tests of `granflow sweep` (docs/sweeps.md): the results table,
//! resuming, failed cases, several bases and bad sweep files. The cases are
//! tiny (box 4 D, strains <= 1).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn base_case() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/cases/good/linear-small.toml")
}

/// A fresh, empty scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("granflow-sweep-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch directory");
    d
}

/// Copy the base case next to a sweep file `text` in `dir`; returns the
/// sweep file's path.
fn sweep_file(dir: &Path, text: &str) -> PathBuf {
    std::fs::copy(base_case(), dir.join("linear-small.toml")).expect("copy the base case");
    let p = dir.join("sweep.toml");
    std::fs::write(&p, text).expect("write the sweep file");
    p
}

fn granflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granflow"))
        .args(args)
        .output()
        .expect("the granflow binary runs")
}

fn sweep(file: &Path, out: &Path) -> Output {
    granflow(&[
        "sweep",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--jobs",
        "2",
        "--quiet",
    ])
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn read_json(path: &Path) -> serde_json::Value {
    let t = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&t).expect("valid JSON")
}

/// A minimal RFC 4180 reader: the rows of a CSV text as fields.
fn parse_csv(t: &str) -> Vec<Vec<String>> {
    let mut rows = vec![];
    let mut row = vec![];
    let mut field = String::new();
    let mut quoted = false;
    let mut chars = t.chars().peekable();
    while let Some(c) = chars.next() {
        match (quoted, c) {
            (true, '"') if chars.peek() == Some(&'"') => {
                field.push('"');
                chars.next();
            }
            (true, '"') => quoted = false,
            (true, c) => field.push(c),
            (false, '"') => quoted = true,
            (false, ',') => row.push(std::mem::take(&mut field)),
            (false, '\n') => {
                row.push(std::mem::take(&mut field));
                rows.push(std::mem::take(&mut row));
            }
            (false, c) => field.push(c),
        }
    }
    rows
}

const TINY: &str = r#"
base = "linear-small.toml"
name = "tiny"
[grid]
"flow.solid_fraction" = [0.5, 0.6]
"flow.shear_rate" = [0.1, 3.1623e-2]
[set]
"run.strain" = 0.2
"output.snapshots" = 2
"#;

/// Fields every completed row carries (summary fields flattened).
const FIELDS: &[&str] = &[
    "case_id",
    "base",
    "flow.solid_fraction",
    "flow.shear_rate",
    "status",
    "error",
    "tau_xy",
    "tau_xy_err",
    "tau_yy",
    "tau_yy_err",
    "tau_xy_kinetic",
    "tau_xy_contact_err",
    "coordination",
    "coordination_err",
    "contact_duration_over_tc",
    "inertial_number",
    "bulk_friction",
    "mean_overlap_over_d",
    "solid_fraction",
    "shear_rate",
    "law_name",
    "n_particles",
    "steps",
    "wall_seconds",
    "particle_steps_per_second",
    "threads",
    "case_dir",
];

#[test]
fn a_grid_writes_one_row_per_case_and_a_rerun_skips_finished_cases() {
    let dir = scratch("grid");
    let file = sweep_file(&dir, TINY);
    let out = dir.join("out");
    let o = sweep(&file, &out);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(text(&o.stdout).contains("4 cases: 4 completed, 0 reused, 0 failed"));

    let table = read_json(&out.join("results.json"));
    assert_eq!(table["sweep"], "tiny");
    assert_eq!(
        table["grid"],
        serde_json::json!(["flow.solid_fraction", "flow.shear_rate"])
    );
    let columns: Vec<&str> = table["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    for f in FIELDS {
        assert!(columns.contains(f), "column {f} missing from {columns:?}");
    }
    assert_eq!(columns.last(), Some(&"case_dir"));
    let rows = table["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4);
    // Grid order, first axis slowest.
    let points: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| {
            (
                r["flow.solid_fraction"].as_f64().unwrap(),
                r["flow.shear_rate"].as_f64().unwrap(),
            )
        })
        .collect();
    assert_eq!(
        points,
        [(0.5, 0.1), (0.5, 0.031623), (0.6, 0.1), (0.6, 0.031623)]
    );
    for r in rows {
        assert_eq!(r["status"], "completed", "{r}");
        assert!(r["error"].is_null());
        assert_eq!(r["solid_fraction"], r["flow.solid_fraction"]);
        assert_eq!(r["shear_rate"], r["flow.shear_rate"]);
        assert_eq!(r["threads"], 1, "each case runs on one thread");
        assert!(r["tau_xy"].as_f64().unwrap() > 0.0);
        assert!(r["tau_xy_err"].as_f64().unwrap() >= 0.0);
        // The row is the case's summary.json.
        let case_dir = out.join(r["case_dir"].as_str().unwrap());
        let s = read_json(&case_dir.join("summary.json"));
        assert_eq!(r["tau_xy"], s["tau_xy"]["mean"]);
        assert_eq!(r["tau_xy_err"], s["tau_xy"]["std_err"]);
        assert_eq!(r["steps"], s["steps"]);
        assert!(case_dir.join("run.h5").is_file());
        let stored = std::fs::read_to_string(case_dir.join("case.toml")).unwrap();
        assert!(stored.contains("strain = 0.2"), "{stored}");
    }
    assert_eq!(
        rows[1]["case_id"],
        "linear-small__solid_fraction=0.5__shear_rate=0.031623"
    );

    let csv = parse_csv(&std::fs::read_to_string(out.join("results.csv")).unwrap());
    assert_eq!(csv.len(), 5, "header and 4 rows");
    assert_eq!(csv[0], columns);
    let col = |name: &str| columns.iter().position(|c| *c == name).unwrap();
    for (line, r) in csv[1..].iter().zip(rows) {
        assert_eq!(line.len(), columns.len());
        assert_eq!(line[col("case_id")], r["case_id"].as_str().unwrap());
        assert_eq!(line[col("status")], "completed");
        assert_eq!(line[col("error")], "");
        let tau: f64 = line[col("tau_xy")].parse().unwrap();
        assert_eq!(tau, r["tau_xy"].as_f64().unwrap());
    }

    // Rerun: nothing runs again.
    let mtime = |r: &serde_json::Value| {
        let p = out
            .join(r["case_dir"].as_str().unwrap())
            .join("summary.json");
        std::fs::metadata(p).unwrap().modified().unwrap()
    };
    let before: Vec<_> = rows.iter().map(mtime).collect();
    let o = sweep(&file, &out);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("4 cases: 4 completed, 4 reused, 0 failed"),
        "{}",
        text(&o.stdout)
    );
    let after: Vec<_> = rows.iter().map(mtime).collect();
    assert_eq!(before, after, "finished cases are not rerun");
    let again = read_json(&out.join("results.json"));
    assert_eq!(again["rows"], table["rows"]);

    // A changed case, or an unfinished one, is run again; the others are kept.
    let unfinished = out.join(rows[0]["case_dir"].as_str().unwrap());
    std::fs::remove_file(unfinished.join("summary.json")).unwrap();
    let changed = TINY.replace("[0.1, 3.1623e-2]", "[0.1, 0.05]");
    std::fs::write(&file, changed).unwrap();
    let o = sweep(&file, &out);
    assert!(o.status.success(), "{}", text(&o.stderr));
    assert!(
        text(&o.stdout).contains("4 cases: 4 completed, 1 reused, 0 failed"),
        "{}",
        text(&o.stdout)
    );
    assert_eq!(mtime(&rows[2]), before[2], "the unchanged case is kept");
    assert!(unfinished.join("summary.json").is_file());
}

#[test]
fn a_failed_case_is_recorded_and_the_others_finish() {
    // S = 0.8 with the paper's soft linear law: the overlaps pass half a
    // radius within the first strain unit.
    let dir = scratch("failed");
    let file = sweep_file(
        &dir,
        r#"
base = "linear-small.toml"
[grid]
"flow.solid_fraction" = [0.5, 0.6]
"flow.shear_rate" = [0.1, 0.8]
[set]
"run.strain" = 1.0
"run.sample_strain" = 0.05
"output.snapshots" = 2
"#,
    );
    let out = dir.join("out");
    let o = sweep(&file, &out);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o.stderr));
    let err = text(&o.stderr);
    assert!(
        err.contains(
            "case linear-small__solid_fraction=0.5__shear_rate=0.8 failed: no convergence"
        ),
        "{err}"
    );
    assert!(
        err.lines()
            .last()
            .unwrap()
            .starts_with("error: 2 of 4 cases failed"),
        "{err}"
    );
    let table = read_json(&out.join("results.json"));
    let rows = table["rows"].as_array().unwrap();
    let status: Vec<&str> = rows.iter().map(|r| r["status"].as_str().unwrap()).collect();
    assert_eq!(status, ["completed", "failed", "completed", "failed"]);
    for r in rows {
        if r["status"] == "failed" {
            assert!(
                r["error"].as_str().unwrap().starts_with("no convergence"),
                "{r}"
            );
            // What was measured before the failure is kept.
            assert!(r["steps"].as_u64().unwrap() > 0);
        } else {
            assert!(r["error"].is_null());
            assert!(r["strain"].as_f64().unwrap() >= 1.0);
        }
    }
    // A rerun redoes the failed cases only.
    let o = sweep(&file, &out);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o.stdout).contains("4 cases: 2 completed, 2 reused, 2 failed"));
}

#[test]
fn several_bases_are_part_of_the_grid() {
    let dir = scratch("bases");
    std::fs::copy(
        base_case().with_file_name("hertz-quarter-restitution.toml"),
        dir.join("hertz-quarter-restitution.toml"),
    )
    .unwrap();
    let file = sweep_file(
        &dir,
        r#"
bases = ["linear-small.toml", "hertz-quarter-restitution.toml"]
[grid]
"flow.shear_rate" = [0.1]
[set]
"run.strain" = 0.1
"flow.solid_fraction" = 0.55
"output.snapshots" = 0
"#,
    );
    let out = dir.join("out");
    let o = sweep(&file, &out);
    assert!(o.status.success(), "{}", text(&o.stderr));
    let table = read_json(&out.join("results.json"));
    let rows = table["rows"].as_array().unwrap();
    let ids: Vec<&str> = rows
        .iter()
        .map(|r| r["case_id"].as_str().unwrap())
        .collect();
    assert_eq!(
        ids,
        [
            "linear-small__shear_rate=0.1",
            "hertz-quarter-restitution__shear_rate=0.1"
        ]
    );
    assert_eq!(rows[0]["law_name"], "linear");
    assert_eq!(rows[1]["law_name"], "hertz");
    assert_eq!(rows[1]["base"], "hertz-quarter-restitution.toml");
    assert_eq!(rows[1]["solid_fraction"], 0.55);
}

#[test]
fn a_bad_sweep_exits_2_naming_the_key_and_runs_nothing() {
    let bad: &[(&str, &str, &str)] = &[
        (
            r#"base = "linear-small.toml"
[grid]
"flow.solidfraction" = [0.5]
"#,
            "unknown-grid-key",
            "sweep.toml:3:1: `grid.\"flow.solidfraction\"`: unknown case key; known keys: name, ",
        ),
        (
            r#"base = "linear-small.toml"
[grid]
"flow.shear_rate" = [0.1]
"flow.solid_fraction" = [0.5, 0.8]
"#,
            "bad-value",
            "sweep.toml:4:1: `grid.\"flow.solid_fraction\"`: value 0.8 (case linear-small__shear_rate=0.1__solid_fraction=0.8): invalid value 0.8: expected a solid fraction in (0, 0.74)",
        ),
        (
            "base = \"linear-small.toml\"\n[set]\n\"run.strain\" = \"long\"\n",
            "bad-set-type",
            "sweep.toml:3:1: `set.\"run.strain\"`: value \"long\" (case linear-small): invalid type: string \"long\", expected f64",
        ),
        (
            "bases = \"linear-small.toml\"\n",
            "bases-not-array",
            "sweep.toml:1:1: `bases`: expected a non-empty array of path strings",
        ),
        (
            "base = \"missing.toml\"\n",
            "missing-base",
            "sweep.toml:1:1: `base`: ",
        ),
        (
            "base = \"linear-small.toml\"\njobs = 3\n",
            "unknown-top-key",
            "sweep.toml:2:1: `jobs`: unknown sweep key; expected one of name, base, bases, grid, set",
        ),
        (
            "base = \"linear-small.toml\"\n[grid]\n\"flow.shear_rate\" = 0.1\n",
            "grid-not-array",
            "sweep.toml:3:1: `grid.\"flow.shear_rate\"`: expected a non-empty array of values",
        ),
        (
            "base = \"linear-small.toml\"\n[grid]\n\"run.strain\" = [1.0]\n[set]\n\"run.strain\" = 2.0\n",
            "grid-and-set",
            "`grid.\"run.strain\"`: given in both [grid] and [set]",
        ),
    ];
    for (sweep_text, name, expected) in bad {
        let dir = scratch(name);
        let file = sweep_file(&dir, sweep_text);
        let out = dir.join("out");
        let o = sweep(&file, &out);
        let err = text(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: {err}");
        let err = err
            .strip_prefix("error: ")
            .unwrap_or_else(|| panic!("{name}: {err}"));
        let err = err
            .strip_prefix(&format!("{}", dir.display()))
            .unwrap_or(err);
        assert!(
            err.contains(expected),
            "{name}: {err}\n  expected: {expected}"
        );
        assert!(!out.exists(), "{name}: nothing is written");
    }
    // --jobs 0.
    let dir = scratch("jobs");
    let file = sweep_file(&dir, TINY);
    let o = granflow(&[
        "sweep",
        file.to_str().unwrap(),
        "--jobs",
        "0",
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        text(&o.stderr),
        "error: invalid value 0 for --jobs: expected at least 1\n"
    );
}
