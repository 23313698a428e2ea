//! End-to-end tests of `granflow run`: every case fixture of
//! `tests/fixtures/cases/{good,bad}`, overrides, output directories, thread
//! determinism and the layout of `summary.json` and `run.h5`
//! (docs/output-format.md). The runs are tiny (boxes of 4-5 D, strains <= 0.5).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn fixtures(kind: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/cases")
        .join(kind)
}

/// The `.toml` files of a fixture folder, sorted.
fn fixture_files(kind: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(fixtures(kind))
        .expect("fixture folder")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    v.sort();
    assert!(!v.is_empty(), "no fixtures in {kind}");
    v
}

/// A fresh, empty scratch directory for one test.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("granflow-run-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch directory");
    d
}

fn granflow_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granflow"))
        .current_dir(dir)
        .args(args)
        .output()
        .expect("the granflow binary runs")
}

fn granflow(args: &[&str]) -> Output {
    granflow_in(Path::new(env!("CARGO_MANIFEST_DIR")), args)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn read_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).expect("summary.json parses")
}

/// Names of the files in `dir` (empty when it does not exist).
fn files_in(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .map(|r| {
            r.map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default()
}

/// Run a case file with `--quiet` into `out`, asserting success.
fn run_ok(case: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    let mut args = vec![
        "run",
        case.to_str().expect("utf-8 path"),
        "--out",
        out.to_str().expect("utf-8 path"),
        "--quiet",
    ];
    args.extend_from_slice(extra);
    let o = granflow(&args);
    assert!(
        o.status.success(),
        "{args:?}: status {:?}, stderr {}",
        o.status.code(),
        stderr(&o)
    );
    assert_eq!(
        stderr(&o),
        "",
        "nothing on stderr when it is not a terminal"
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("tau*_xy"), "{stdout}");
    let mut files = files_in(out);
    files.sort();
    assert_eq!(files, ["run.h5", "summary.json"], "no partial files left");
    read_json(&out.join("summary.json"))
}

/// The fields of DESIGN.md §2.4 (and the run identification) in summary.json.
const ESTIMATES: &[&str] = &[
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
    "coordination",
    "inertial_number",
    "bulk_friction",
    "mean_overlap_over_d",
    "max_overlap_over_d",
];
const SCALARS: &[&str] = &[
    "contact_duration_s",
    "contact_duration_over_tc",
    "solid_fraction",
    "shear_rate",
    "law",
    "dt",
    "n_particles",
    "seed",
    "steps",
    "wall_seconds",
    "particle_steps_per_second",
    "threads",
    "case",
    "status",
    "error",
    "granflow_version",
    "samples",
    "strain",
];

fn check_summary_fields(s: &serde_json::Value, what: &str) {
    for k in ESTIMATES {
        let e = &s[k];
        assert!(
            e.get("mean").is_some() && e.get("std_err").is_some(),
            "{what}: `{k}` is not an estimate: {e}"
        );
    }
    for k in SCALARS {
        assert!(s.get(k).is_some(), "{what}: `{k}` missing");
    }
    for k in ["name", "k", "c", "alpha", "beta", "tension"] {
        assert!(s["law"].get(k).is_some(), "{what}: `law.{k}` missing");
    }
    assert_eq!(s["status"], "completed", "{what}");
    assert!(s["error"].is_null(), "{what}");
    assert!(s["tau_xy"]["mean"].as_f64().is_some(), "{what}: tau_xy");
    assert!(s["steps"].as_u64().unwrap() > 0, "{what}");
    assert!(s["samples"].as_u64().unwrap() > 0, "{what}");
}

#[test]
fn bad_fixtures_exit_2_with_their_pinned_message_and_write_nothing() {
    let out_root = scratch("bad");
    for path in fixture_files("bad") {
        let name = path.file_name().unwrap().to_str().unwrap().to_string();
        let text = std::fs::read_to_string(&path).unwrap();
        let expected = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{name}: first line must be `# expect: <message>`"));
        let out = out_root.join(&name);
        // Run from the fixture folder so that messages name the bare file.
        let o = granflow_in(
            &fixtures("bad"),
            &["run", &name, "--out", out.to_str().unwrap(), "--quiet"],
        );
        assert_eq!(o.status.code(), Some(2), "{name}: {}", stderr(&o));
        assert_eq!(stderr(&o), format!("error: {expected}\n"), "{name}");
        assert!(o.stdout.is_empty(), "{name}");
        assert!(
            !out.join("summary.json").exists() && !out.join("run.h5").exists(),
            "{name}: result files written"
        );
        assert!(
            files_in(&out).is_empty(),
            "{name}: {:?} left in the output directory",
            files_in(&out)
        );
    }
}

#[test]
fn good_fixtures_run_and_write_the_summary_fields() {
    let out_root = scratch("good");
    for path in fixture_files("good") {
        let name = path.file_stem().unwrap().to_str().unwrap().to_string();
        let out = out_root.join(&name);
        let s = run_ok(&path, &out, &["--threads", "1"]);
        check_summary_fields(&s, &name);
        let text = std::fs::read_to_string(&path).unwrap();
        let case_name = text
            .lines()
            .find_map(|l| l.strip_prefix("name = "))
            .unwrap()
            .trim_matches('"');
        assert_eq!(s["case"], case_name);
        assert_eq!(s["threads"], 1);
    }
}

#[test]
fn set_overrides_a_value_and_a_bad_path_is_named() {
    let out = scratch("set");
    let case = fixtures("good").join("linear-small.toml");
    let s = run_ok(
        &case,
        &out,
        &[
            "--set",
            "flow.solid_fraction=0.5",
            "--set",
            "run.strain=0.1",
        ],
    );
    assert_eq!(s["solid_fraction"], 0.5);
    assert!(s["strain"].as_f64().unwrap() < 0.2, "{}", s["strain"]);

    let out = scratch("set-bad");
    let o = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "flow.solid_fractio=0.5",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.starts_with("error: --set: unknown key `flow.solid_fractio`"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(files_in(&out).is_empty());

    // A value out of range through --set names the key.
    let o = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--set",
        "flow.solid_fraction=0.9",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("`flow.solid_fraction`: invalid value 0.9"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn missing_case_file_exits_2() {
    let out = scratch("missing");
    let o = granflow(&[
        "run",
        "no/such/case.toml",
        "--out",
        out.join("x").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = stderr(&o);
    assert!(
        e.starts_with("error: no/such/case.toml: cannot read the case file:"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(!out.join("x").exists());
}

#[test]
fn unwritable_output_directory_exits_2() {
    let root = scratch("unwritable");
    let file = root.join("a-file");
    std::fs::write(&file, "not a directory").unwrap();
    let bad = file.join("out");
    let case = fixtures("good").join("linear-small.toml");
    let o = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.starts_with(&format!(
            "error: cannot create the output directory {}:",
            bad.display()
        )),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
}

#[test]
fn zero_threads_is_bad_input() {
    let case = fixtures("good").join("linear-small.toml");
    let out = scratch("threads0");
    let o = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--threads",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(
        stderr(&o),
        "error: invalid value 0 for --threads: expected at least 1\n"
    );
    assert!(files_in(&out).is_empty());
}

/// Summary fields that measure the cost, not the physics.
const COST: &[&str] = &["wall_seconds", "particle_steps_per_second", "threads"];

#[test]
fn one_and_two_threads_give_bit_identical_physics() {
    // A 5 D box holds about 140 grains: two particle chunks and several
    // pair chunks, so the parallel paths really run.
    let case = fixtures("good").join("linear-small.toml");
    let set = [
        "--set",
        "box.size_in_diameters=[5, 5, 5]",
        "--set",
        "run.strain=0.5",
    ];
    let root = scratch("threads");
    let (one, two) = (root.join("one"), root.join("two"));
    let mut a = run_ok(&case, &one, &[&set[..], &["--threads", "1"]].concat());
    let mut b = run_ok(&case, &two, &[&set[..], &["--threads", "2"]].concat());
    assert_eq!(a["threads"], 1);
    // Below PARALLEL_MIN_PARTICLES (20,000) a step runs on one thread even
    // in a larger pool; the core tests force the parallel path in small
    // boxes to check its bits.
    assert_eq!(b["threads"], 1);
    assert!(a["n_particles"].as_u64().unwrap() > 128);
    for k in COST {
        a.as_object_mut().unwrap().remove(*k);
        b.as_object_mut().unwrap().remove(*k);
    }
    // JSON numbers are written in shortest round-trip form, so equal values
    // mean equal bits.
    assert_eq!(a, b);
    // The stored series agree bit for bit too.
    let fa = hdf5::File::open(one.join("run.h5")).unwrap();
    let fb = hdf5::File::open(two.join("run.h5")).unwrap();
    for name in ["tau_xy", "tau_yy_contact", "fluctuation_energy"] {
        let x: Vec<f64> = fa
            .dataset(&format!("series/{name}"))
            .unwrap()
            .read_raw()
            .unwrap();
        let y: Vec<f64> = fb
            .dataset(&format!("series/{name}"))
            .unwrap()
            .read_raw()
            .unwrap();
        let bits = |v: &[f64]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&x), bits(&y), "series/{name}");
    }
    let pa: Vec<f64> = fa
        .dataset("snapshots/0002/position")
        .unwrap()
        .read_raw()
        .unwrap();
    let pb: Vec<f64> = fb
        .dataset("snapshots/0002/position")
        .unwrap()
        .read_raw()
        .unwrap();
    assert!(pa.iter().zip(&pb).all(|(x, y)| x.to_bits() == y.to_bits()));
}

fn str_attr(loc: &hdf5::Location, name: &str) -> String {
    let v: hdf5::types::VarLenUnicode = loc
        .attr(name)
        .unwrap_or_else(|e| panic!("attribute {name}: {e}"))
        .read_scalar()
        .unwrap();
    v.as_str().to_string()
}

fn f64_attr(loc: &hdf5::Location, name: &str) -> f64 {
    loc.attr(name)
        .unwrap_or_else(|e| panic!("attribute {name}: {e}"))
        .read_scalar()
        .unwrap()
}

#[test]
fn hdf5_file_has_the_documented_layout() {
    let case = fixtures("good").join("linear-small.toml");
    let out = scratch("hdf5");
    let s = run_ok(&case, &out, &["--threads", "1"]);
    let f = hdf5::File::open(out.join("run.h5")).expect("run.h5 opens");

    let version: i64 = f.attr("format_version").unwrap().read_scalar().unwrap();
    assert_eq!(version, 1);
    assert_eq!(str_attr(&f, "granflow_version"), s["granflow_version"]);
    assert_eq!(str_attr(&f, "case_name"), "linear-small");
    assert_eq!(str_attr(&f, "source"), case.to_str().unwrap());
    let toml = str_attr(&f, "case_toml");
    assert!(toml.contains("name = \"linear-small\""), "{toml}");
    let stored: serde_json::Value = serde_json::from_str(&str_attr(&f, "summary_json")).unwrap();
    assert_eq!(stored, s, "summary_json attribute equals summary.json");

    let n_samples = s["samples"].as_u64().unwrap() as usize;
    let series = f.group("series").unwrap();
    for name in [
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
    ] {
        let ds = series
            .dataset(name)
            .unwrap_or_else(|e| panic!("series/{name}: {e}"));
        assert_eq!(ds.shape(), [n_samples], "series/{name}");
        let v: Vec<f64> = ds.read_raw().unwrap();
        assert!(v.iter().all(|x| x.is_finite()), "series/{name}");
    }
    let ds = series.dataset("step").unwrap();
    assert_eq!(ds.shape(), [n_samples], "series/step");
    let _: Vec<u64> = ds.read_raw().unwrap();
    // The series are the dimensionless stresses: their mean over the steady
    // window is the summary's tau_xy.
    let tau: Vec<f64> = series.dataset("tau_xy").unwrap().read_raw().unwrap();
    let steady = s["steady_samples"].as_u64().unwrap() as usize;
    let window = &tau[n_samples - steady..];
    let mean = window.iter().sum::<f64>() / window.len() as f64;
    let expected = s["tau_xy"]["mean"].as_f64().unwrap();
    assert!(
        (mean - expected).abs() <= 1e-9 * expected.abs().max(1.0),
        "{mean} vs {expected}"
    );
    let kin: Vec<f64> = series
        .dataset("tau_xy_kinetic")
        .unwrap()
        .read_raw()
        .unwrap();
    let con: Vec<f64> = series
        .dataset("tau_xy_contact")
        .unwrap()
        .read_raw()
        .unwrap();
    for k in 0..n_samples {
        assert!((kin[k] + con[k] - tau[k]).abs() <= 1e-12 * tau[k].abs().max(1.0));
    }
    let steps: Vec<u64> = series.dataset("step").unwrap().read_raw().unwrap();
    assert!(steps.windows(2).all(|w| w[0] < w[1]));

    // Three snapshots (output.snapshots = 3): initial, middle, final.
    let snaps = f.group("snapshots").unwrap();
    let mut names = snaps.member_names().unwrap();
    names.sort();
    assert_eq!(names, ["0000", "0001", "0002"]);
    let n = s["n_particles"].as_u64().unwrap() as usize;
    let target = 0.3;
    for (k, name) in names.iter().enumerate() {
        let g = snaps.group(name).unwrap();
        let step: u64 = g.attr("step").unwrap().read_scalar().unwrap();
        let strain = f64_attr(&g, "strain");
        let time = f64_attr(&g, "time");
        let offset = f64_attr(&g, "offset");
        let want = target * k as f64 / 2.0;
        assert!(
            strain >= want && strain < want + 0.01,
            "{name}: strain {strain}, want {want}"
        );
        assert!(time >= 0.0 && offset >= 0.0);
        assert_eq!(step == 0, k == 0);
        assert_eq!(g.dataset("position").unwrap().shape(), [n, 3]);
        assert_eq!(g.dataset("velocity").unwrap().shape(), [n, 3]);
        assert_eq!(g.dataset("radius").unwrap().shape(), [n]);
        let r: Vec<f64> = g.dataset("radius").unwrap().read_raw().unwrap();
        assert!(r.iter().all(|r| *r > 0.004 && *r < 0.006));
    }
    let last = snaps.group("0002").unwrap();
    let last_step: u64 = last.attr("step").unwrap().read_scalar().unwrap();
    assert_eq!(last_step, s["steps"].as_u64().unwrap());
}

#[test]
fn a_numerical_blow_up_keeps_the_measurements_and_exits_1() {
    // Contacts far too soft for the shear rate: overlaps pass half a radius
    // within a few steps.
    let case = fixtures("good").join("linear-small.toml");
    let out = scratch("blowup");
    let o = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--quiet",
        "--set",
        "contact.k=10",
        "--set",
        "contact.c=0",
        "--set",
        "flow.shear_rate=0.3",
        "--set",
        "run.strain=2",
        "--set",
        "run.sample_strain=0.05",
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.starts_with("error: no convergence: step "), "{e}");
    assert_eq!(e.lines().count(), 1, "{e}");
    let s = read_json(&out.join("summary.json"));
    assert_eq!(s["status"], "failed");
    assert!(s["error"].as_str().unwrap().starts_with("no convergence"));
    let f = hdf5::File::open(out.join("run.h5")).expect("run.h5 opens");
    let n = s["samples"].as_u64().unwrap() as usize;
    assert_eq!(f.dataset("series/tau_xy").unwrap().shape(), [n]);
    assert!(f.attr("summary_json").is_ok());
}

#[test]
fn target_relative_error_stops_the_run_early_and_says_so() {
    let case = fixtures("good").join("linear-small.toml");
    let out = scratch("target-error");
    let s = run_ok(
        &case,
        &out,
        &[
            "--set",
            "run.strain=30",
            "--set",
            "run.target_relative_error=0.2",
            "--set",
            "flow.solid_fraction=0.5",
        ],
    );
    assert_eq!(s["stopped_at_target_error"], true, "{s}");
    let strain = s["strain"].as_f64().unwrap();
    assert!(strain < 30.0, "stopped at strain {strain}");
    for k in ["tau_xy", "tau_yy"] {
        let rel = s[k]["std_err"].as_f64().unwrap() / s[k]["mean"].as_f64().unwrap();
        assert!(rel.abs() <= 0.2, "{k}: {rel}");
    }
    assert!(s["steady_samples"].as_u64().unwrap() >= 256);
    // Without the target the same case runs to the end.
    let full = run_ok(
        &case,
        &scratch("target-error-full"),
        &["--set", "run.strain=3"],
    );
    assert_eq!(full["stopped_at_target_error"], false);
    let out = granflow(&[
        "run",
        case.to_str().unwrap(),
        "--set",
        "run.target_relative_error=0",
        "--out",
        scratch("te-bad").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        stderr(&out).contains("`run.target_relative_error`"),
        "{}",
        stderr(&out)
    );
}

#[test]
fn sigterm_and_sigint_save_the_measurements_and_exit_130() {
    for signal in ["-TERM", "-INT"] {
        let case = fixtures("good").join("linear-small.toml");
        let out = scratch(&format!("signal{signal}"));
        let child = Command::new(env!("CARGO_BIN_EXE_granflow"))
            .args([
                "run",
                case.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--quiet",
                "--set",
                "run.strain=100000",
            ])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("granflow starts");
        // Wait until the run is under way (its HDF5 file exists).
        let partial = out.join("run.h5.partial");
        let t0 = std::time::Instant::now();
        while !partial.exists() && t0.elapsed().as_secs() < 20 {
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        std::thread::sleep(std::time::Duration::from_millis(300));
        let status = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(status.success());
        let o = child.wait_with_output().expect("granflow exits");
        assert_eq!(o.status.code(), Some(130), "{signal}: {}", stderr(&o));
        assert!(
            stderr(&o).starts_with("error: interrupted by a signal at step"),
            "{}",
            stderr(&o)
        );
        let s = read_json(&out.join("summary.json"));
        assert_eq!(s["status"], "interrupted");
        assert!(s["steps"].as_u64().unwrap() > 0);
        // The HDF5 file was closed cleanly under its final name.
        let f = hdf5::File::open(out.join("run.h5")).expect("run.h5 opens");
        let n = f.dataset("series/strain").expect("series").size();
        assert!(n > 0);
        assert!(!partial.exists());
        // ... and the full state was saved for --resume.
        assert!(
            out.join("checkpoint.gfck").exists(),
            "{signal}: no checkpoint"
        );
    }
}
