//! End-to-end tests of `granflow collide` and `granflow calibrate`: JSON
//! contract, physics through the CLI, and bad input (exit status 2, one
//! line naming the option).

use std::process::{Command, Output};

fn granflow(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granflow"))
        .args(args)
        .output()
        .expect("the granflow binary runs")
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = granflow(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("valid JSON on stdout")
}

const PAPER: [&str; 4] = ["--diameter", "0.01", "--density", "1000"];

fn with_paper<'a>(args: &[&'a str]) -> Vec<&'a str> {
    let mut v = args.to_vec();
    v.extend_from_slice(&PAPER);
    v
}

#[test]
fn collide_json_has_the_contract_fields() {
    let j = json(&with_paper(&[
        "collide", "--law", "hertz", "--k", "1e6", "--beta", "0.5", "--c", "75.26", "--v0", "0.6",
        "--json",
    ]));
    for key in [
        "restitution",
        "contact_time",
        "max_overlap",
        "max_force",
        "min_force",
        "dissipated_energy",
        "law",
    ] {
        assert!(j.get(key).is_some(), "missing {key}: {j}");
    }
    assert_eq!(j["law"]["name"], "hertz");
    assert_eq!(j["law"]["beta"], 0.5);
    assert_eq!(j["law"]["tension"], "allowed");
    let e = j["restitution"].as_f64().unwrap();
    assert!((e - 0.5978).abs() < 1e-3, "{e}");
    assert!(j["min_force"].as_f64().unwrap() < 0.0, "force reversal");
}

#[test]
fn calibrate_reproduces_table1_through_the_cli() {
    let j = json(&with_paper(&[
        "calibrate",
        "--law",
        "linear",
        "--k",
        "1e4",
        "--restitution",
        "0.6",
        "--json",
    ]));
    assert!((j["c"].as_f64().unwrap() - 0.52).abs() < 0.005);
    assert_eq!(j["method"], "closed_form");
    let j = json(&with_paper(&[
        "calibrate",
        "--law",
        "hertz",
        "--k",
        "1e6",
        "--beta",
        "0.25",
        "--restitution",
        "0.4",
        "--json",
    ]));
    assert!((j["c"].as_f64().unwrap() - 10.13).abs() < 0.005);
    assert_eq!(j["method"], "root_finding");
    assert_eq!(j["velocity_independent"], true);
    assert_eq!(j["v0"], 0.6);
}

#[test]
fn collide_with_a_restitution_target_calibrates_first() {
    let j = json(&with_paper(&[
        "collide",
        "--law",
        "hertz",
        "--k",
        "1e6",
        "--beta",
        "0.5",
        "--restitution",
        "0.1",
        "--v0",
        "0.6",
        "--json",
    ]));
    assert!((j["restitution"].as_f64().unwrap() - 0.1).abs() < 1e-9);
    assert!(j["calibrated_c"].as_f64().unwrap() > 300.0);
}

#[test]
fn fixed_step_and_series_output() {
    let dir = std::env::temp_dir().join(format!("granflow-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let csv = dir.join("series.csv");
    let csv_s = csv.to_str().unwrap();
    let j = json(&with_paper(&[
        "collide",
        "--k",
        "1e4",
        "--c",
        "0.52",
        "--v0",
        "0.6",
        "--method",
        "fixed",
        "--steps-per-contact",
        "50",
        "--series",
        csv_s,
        "--json",
    ]));
    assert_eq!(j["method"], "fixed");
    let dt = j["dt"].as_f64().unwrap();
    assert!((dt - 5.150090618e-4 / 50.0).abs() < 1e-12, "{dt}");
    let text = std::fs::read_to_string(&csv).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "time_s,overlap_m,force_n,velocity_m_per_s");
    assert!(lines.len() > 45, "{} rows", lines.len());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn overdamped_collision_reports_no_rebound() {
    let j = json(&with_paper(&[
        "collide", "--k", "1e4", "--c", "100", "--v0", "0.6", "--json",
    ]));
    assert_eq!(j["outcome"], "no_rebound");
    assert_eq!(j["restitution"], 0.0);
    assert!(j["contact_time"].is_null());
}

/// Bad input: exit status 2 and exactly this message on stderr.
#[test]
fn bad_input_exits_2_naming_the_option() {
    let cases: &[(&[&str], &str)] = &[
        (&["collide", "--k", "-1", "--v0", "0.6"], "error: invalid value -1 for --k: expected a finite number > 0"),
        (&["collide", "--law", "spring", "--k", "1", "--v0", "0.6"], "error: invalid value spring for --law: expected one of linear, hertz, power"),
        (&["collide", "--law", "hertz", "--k", "1e6", "--v0", "0.6"], "error: missing --beta: expected a damping exponent >= 0 for law hertz (0.25 or 0.5 in the paper)"),
        (&["collide", "--k", "1e4", "--v0", "0"], "error: invalid value 0 for --v0: expected a finite number > 0"),
        (&["collide", "--k", "1e4", "--c", "-0.5", "--v0", "0.6"], "error: invalid value -0.5 for --c: expected a finite number >= 0"),
        (&["collide", "--k", "1e4", "--c", "0.5", "--restitution", "0.5", "--v0", "0.6"], "error: conflicting --c: give at most one of c, a, restitution"),
        (&["collide", "--k", "1e4", "--v0", "0.6", "--method", "fixed"], "error: --method fixed needs exactly one of --dt or --steps-per-contact"),
        (&["collide", "--k", "1e4", "--v0", "0.6", "--method", "fixed", "--dt", "1"], "error: invalid value 1 for --dt: expected a time step below half the undamped contact time"),
        (&["calibrate", "--k", "1e4", "--restitution", "1.5"], "error: invalid value 1.5 for --restitution: expected a restitution in (0, 1]"),
        (&["calibrate", "--k", "1e4", "--restitution", "0"], "error: invalid value 0 for --restitution: expected a restitution in (0, 1]"),
        (&["calibrate", "--law", "power", "--k", "1e4", "--beta", "0.1", "--restitution", "0.5"], "error: missing --alpha: expected a stiffness exponent > 0 for law power"),
        (&["calibrate", "--law", "power", "--k", "1e4", "--alpha", "5", "--beta", "0.1", "--restitution", "0.5"], "error: invalid value 5 for --alpha: expected a stiffness exponent in (0, 4]"),
    ];
    for (args, message) in cases {
        let out = granflow(&with_paper(args));
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(stderr.trim_end(), *message, "{args:?}");
        assert!(out.stdout.is_empty(), "{args:?}: no partial output");
    }
    // Without mass information.
    let out = granflow(&["collide", "--k", "1e4", "--v0", "0.6"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing --mass-eff"));
    // clap's own errors (unknown option, non-number) are status 2 as well.
    let out = granflow(&["collide", "--v0", "abc"]);
    assert_eq!(out.status.code(), Some(2));
    let out = granflow(&["collide", "--stiffness", "1", "--v0", "1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(!String::from_utf8_lossy(&out.stderr).contains("panicked"));
}
