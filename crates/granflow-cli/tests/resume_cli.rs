//! Checkpoints and `--resume` end to end (docs/reliability.md): a run killed
//! with SIGKILL or stopped by SIGTERM and resumed finishes with the summary
//! and the HDF5 series of the uninterrupted run, to the bit; a damaged or
//! foreign checkpoint is bad input (exit 2) and changes nothing; a sweep
//! killed in the middle resumes without redoing finished cases.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

fn case() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/cases/good/linear-small.toml")
}

/// A run of a few seconds: box 6 D (about 400 grains), phi 0.6, S 0.1.
const LONG: &[&str] = &[
    "--set",
    "box.size_in_diameters=[6, 6, 6]",
    "--set",
    "run.strain=250",
    "--set",
    "run.sample_strain=0.1",
    "--set",
    "output.snapshots=6",
];

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("granflow-resume-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch directory");
    d
}

fn args<'a>(out: &'a Path, extra: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![
        "run",
        case_str(),
        "--out",
        out.to_str().expect("utf-8"),
        "--quiet",
    ];
    v.extend_from_slice(LONG);
    v.extend_from_slice(extra);
    v
}

fn case_str() -> &'static str {
    Box::leak(case().to_str().expect("utf-8").to_string().into_boxed_str())
}

fn granflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granflow"))
        .args(args)
        .output()
        .expect("granflow runs")
}

fn spawn(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_granflow"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("granflow starts")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Wait (at most 60 s) until `path` exists.
fn wait_for(path: &Path) {
    let t0 = Instant::now();
    while !path.exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// summary.json without the cost fields (they measure the process).
fn physics(dir: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(dir.join("summary.json")).expect("summary.json");
    let mut v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    let o = v.as_object_mut().expect("object");
    for k in ["wall_seconds", "particle_steps_per_second", "threads"] {
        assert!(o.remove(k).is_some(), "{k} missing");
    }
    v
}

/// Every series and snapshot dataset of run.h5, as bits.
fn hdf5_data(dir: &Path) -> Vec<(String, Vec<u64>)> {
    let f = hdf5::File::open(dir.join("run.h5")).expect("run.h5 opens");
    let mut out = Vec::new();
    let series = f.group("series").expect("series");
    let mut names = series.member_names().expect("names");
    names.sort();
    for n in names {
        let ds = series.dataset(&n).expect("dataset");
        let bits: Vec<u64> = if n == "step" {
            ds.read_raw::<u64>().expect("u64")
        } else {
            ds.read_raw::<f64>()
                .expect("f64")
                .iter()
                .map(|x| x.to_bits())
                .collect()
        };
        out.push((format!("series/{n}"), bits));
    }
    let snaps = f.group("snapshots").expect("snapshots");
    let mut names = snaps.member_names().expect("names");
    names.sort();
    for n in names {
        let g = snaps.group(&n).expect("group");
        let step: u64 = g.attr("step").expect("step").read_scalar().expect("u64");
        out.push((format!("snapshots/{n}/step"), vec![step]));
        for d in ["position", "velocity", "radius"] {
            let v = g.dataset(d).expect(d).read_raw::<f64>().expect("f64");
            out.push((
                format!("snapshots/{n}/{d}"),
                v.iter().map(|x| x.to_bits()).collect(),
            ));
        }
    }
    out
}

fn assert_same_run(a: &Path, b: &Path, what: &str) {
    assert_eq!(physics(a), physics(b), "{what}: summary.json differs");
    let (da, db) = (hdf5_data(a), hdf5_data(b));
    assert_eq!(da.len(), db.len(), "{what}: run.h5 datasets differ");
    for ((na, va), (nb, vb)) in da.iter().zip(&db) {
        assert_eq!(na, nb, "{what}");
        assert!(va == vb, "{what}: {na} differs");
    }
}

#[test]
fn killed_or_stopped_runs_resume_to_the_bit() {
    let root = scratch("kill");
    let reference = root.join("reference");
    let o = granflow(&args(&reference, &["--threads", "1"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!reference.join("checkpoint.gfck").exists());

    // SIGKILL after the first checkpoint, resumed on another thread count.
    let killed = root.join("killed");
    let mut child = spawn(&args(
        &killed,
        &["--threads", "2", "--checkpoint-every", "0.3"],
    ));
    wait_for(&killed.join("checkpoint.gfck"));
    std::thread::sleep(Duration::from_millis(400));
    assert!(
        child.try_wait().expect("status").is_none(),
        "the run finished before it could be killed"
    );
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
    assert!(!killed.join("summary.json").exists());
    assert!(killed.join("run.h5.partial").exists());
    let o = granflow(&args(&killed, &["--threads", "1", "--resume"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).starts_with("resuming from ") && stderr(&o).contains(" at step "),
        "{}",
        stderr(&o)
    );
    assert_same_run(&reference, &killed, "SIGKILL + --resume");
    assert!(
        !killed.join("checkpoint.gfck").exists(),
        "removed at the end"
    );
    assert!(!killed.join("run.h5.partial").exists());

    // SIGTERM writes a checkpoint itself and exits 130.
    let stopped = root.join("stopped");
    let child = spawn(&args(&stopped, &["--checkpoint-every", "0"]));
    wait_for(&stopped.join("run.h5.partial"));
    std::thread::sleep(Duration::from_millis(500));
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let o = child.wait_with_output().expect("exits");
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("(continue with --resume)"),
        "{}",
        stderr(&o)
    );
    assert!(stopped.join("checkpoint.gfck").exists());
    let o = granflow(&args(&stopped, &["--resume"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert_same_run(&reference, &stopped, "SIGTERM + --resume");

    // Resuming a completed run is a no-op; without a checkpoint it starts afresh.
    let o = granflow(&args(&stopped, &["--resume"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).starts_with("nothing to resume: "),
        "{}",
        stderr(&o)
    );
    let fresh = root.join("fresh");
    let o = granflow(&args(&fresh, &["--resume"]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(stderr(&o).starts_with("no checkpoint "), "{}", stderr(&o));
    assert_same_run(&reference, &fresh, "--resume without a checkpoint");
    let _ = std::fs::remove_dir_all(&root);
}

/// A short run stopped by SIGTERM, leaving a checkpoint.
fn interrupted_run(out: &Path) {
    let child = spawn(&args(out, &["--set", "run.strain=100000"]));
    wait_for(&out.join("run.h5.partial"));
    std::thread::sleep(Duration::from_millis(300));
    terminate(child);
    assert!(out.join("checkpoint.gfck").exists());
}

/// SIGTERM to a running `granflow run`; it must exit with status 130.
fn terminate(child: std::process::Child) -> std::process::Output {
    Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs");
    let o = child.wait_with_output().expect("exits");
    assert_eq!(o.status.code(), Some(130), "{}", stderr(&o));
    o
}

#[test]
fn damaged_or_foreign_checkpoints_exit_2_and_change_nothing() {
    let out = scratch("bad");
    interrupted_run(&out);
    let ckpt = out.join("checkpoint.gfck");
    let good = std::fs::read(&ckpt).expect("checkpoint");
    let before = |p: &str| std::fs::read(out.join(p)).expect(p);
    let (summary, h5) = (before("summary.json"), before("run.h5"));
    let shown = ckpt.display().to_string();
    let cases: Vec<(Vec<u8>, Vec<&str>, String)> = vec![
        (
            good[..good.len() / 3].to_vec(),
            vec!["--set", "run.strain=100000"],
            format!("error: cannot resume from {shown}: truncated: "),
        ),
        (
            {
                let mut b = good.clone();
                let k = b.len() / 2;
                b[k] ^= 0x40;
                b
            },
            vec!["--set", "run.strain=100000"],
            format!(
                "error: cannot resume from {shown}: corrupted: the checksum does not match the contents"
            ),
        ),
        (
            {
                let mut b = good.clone();
                b[8] = 7;
                b
            },
            vec!["--set", "run.strain=100000"],
            format!("error: cannot resume from {shown}: checkpoint format 7; this granflow"),
        ),
        (
            good.clone(),
            vec!["--set", "run.strain=100000", "--set", "flow.shear_rate=0.05"],
            format!(
                "error: cannot resume from {shown}: written for a different case (shear_rate: 0.1 in the checkpoint, shear_rate: 0.05 now)"
            ),
        ),
    ];
    for (bytes, extra, message) in cases {
        std::fs::write(&ckpt, &bytes).expect("write");
        let mut a = args(&out, &extra);
        a.push("--resume");
        let o = granflow(&a);
        assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
        assert!(
            stderr(&o).starts_with(&message),
            "{}\nwanted {message}",
            stderr(&o)
        );
        assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
        assert_eq!(
            std::fs::read(&ckpt).expect("kept"),
            bytes,
            "checkpoint kept"
        );
        assert_eq!(before("summary.json"), summary, "summary kept");
        assert_eq!(before("run.h5"), h5, "run.h5 kept");
    }
    // A truncated run.h5 next to a good checkpoint: the run resumes (the
    // series come from the checkpoint) and says which snapshots it lost.
    std::fs::write(&ckpt, &good).expect("restore the checkpoint");
    std::fs::write(out.join("run.h5"), &h5[..h5.len() / 2]).expect("truncate run.h5");
    let mut a = args(&out, &["--set", "run.strain=100000"]);
    a.push("--resume");
    let child = spawn(&a);
    std::thread::sleep(Duration::from_millis(700));
    let o = terminate(child);
    assert!(
        stderr(&o).contains("warning: cannot read the snapshots of ")
            && stderr(&o).contains("the resumed run.h5 lacks the snapshots before step"),
        "{}",
        stderr(&o)
    );
    hdf5::File::open(out.join("run.h5")).expect("a whole run.h5 again");
    let o = granflow(&[
        "run",
        case_str(),
        "--out",
        out.to_str().unwrap(),
        "--checkpoint-every=-1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).starts_with(
            "error: invalid value -1 for --checkpoint-every: expected a wall time in seconds >= 0"
        ),
        "{}",
        stderr(&o)
    );
    let _ = std::fs::remove_dir_all(&out);
}

/// The rows of results.json without the cost columns.
fn results(dir: &Path) -> Vec<serde_json::Value> {
    let text = std::fs::read_to_string(dir.join("results.json")).expect("results.json");
    let v: serde_json::Value = serde_json::from_str(&text).expect("JSON");
    v["rows"]
        .as_array()
        .expect("rows")
        .iter()
        .map(|row| {
            let mut row = row.clone();
            let o = row.as_object_mut().expect("row");
            for k in ["wall_seconds", "particle_steps_per_second", "threads"] {
                o.remove(k);
            }
            row
        })
        .collect()
}

#[test]
fn a_killed_sweep_resumes_without_redoing_finished_cases() {
    let root = scratch("sweep");
    std::fs::copy(case(), root.join("linear-small.toml")).expect("copy");
    let file = root.join("sweep.toml");
    std::fs::write(
        &file,
        r#"name = "kill-test"
base = "linear-small.toml"
[grid]
"flow.solid_fraction" = [0.5, 0.55, 0.6, 0.62]
[set]
"box.size_in_diameters" = [6, 6, 6]
"run.strain" = 60.0
"run.sample_strain" = 0.1
"#,
    )
    .expect("sweep file");
    let sweep = |out: &Path, extra: &[&str]| {
        let mut a = vec![
            "sweep",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--jobs",
            "2",
            "--quiet",
        ];
        a.extend_from_slice(extra);
        a.into_iter().map(String::from).collect::<Vec<_>>()
    };
    let reference = root.join("reference");
    let o = Command::new(env!("CARGO_BIN_EXE_granflow"))
        .args(sweep(&reference, &[]))
        .output()
        .expect("sweep runs");
    assert!(o.status.success(), "{}", stderr(&o));

    let killed = root.join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_granflow"))
        .args(sweep(&killed, &["--checkpoint-every", "0.2"]))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("sweep starts");
    // Kill once a case has finished and another has a checkpoint.
    let cases = killed.join("cases");
    let t0 = Instant::now();
    let finished = |name: &str| {
        std::fs::read_dir(&cases)
            .map(|d| {
                d.filter_map(|e| e.ok())
                    .filter(|e| e.path().join(name).exists())
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect::<Vec<_>>()
            })
            .unwrap_or_default()
    };
    while finished("summary.json").is_empty() || finished("checkpoint.gfck").is_empty() {
        assert!(t0.elapsed() < Duration::from_secs(120), "no progress");
        assert!(
            child.try_wait().expect("status").is_none(),
            "finished too early"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    child.kill().expect("SIGKILL");
    child.wait().expect("reaped");
    let done_before = finished("summary.json");
    let stamps: Vec<_> = done_before
        .iter()
        .map(|c| {
            std::fs::metadata(cases.join(c).join("run.h5"))
                .and_then(|m| m.modified())
                .expect("mtime")
        })
        .collect();
    // The table written so far is whole.
    let partial: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(killed.join("results.json")).expect("results.json"),
    )
    .expect("valid JSON after the kill");
    assert_eq!(partial["rows"].as_array().map(|a| a.len()), Some(4));

    let o = Command::new(env!("CARGO_BIN_EXE_granflow"))
        .args(sweep(&killed, &[]))
        .output()
        .expect("sweep resumes");
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains(&format!("{} reused", done_before.len())),
        "{out}"
    );
    for (c, t) in done_before.iter().zip(&stamps) {
        let now = std::fs::metadata(cases.join(c).join("run.h5"))
            .and_then(|m| m.modified())
            .expect("mtime");
        assert_eq!(&now, t, "{c} was redone");
    }
    assert_eq!(results(&reference), results(&killed));
    assert!(finished("checkpoint.gfck").is_empty());
    let _ = std::fs::remove_dir_all(&root);
}
