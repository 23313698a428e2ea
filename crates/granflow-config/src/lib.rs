//! # granflow-config
//!
//! Case files: the TOML schema ([`schema`]), `--set KEY=VALUE` overrides, and
//! validation whose errors name the key and its line:
//!
//! ```text
//! case.toml:14:18: `flow.solid_fraction`: invalid value 0.8: expected a solid fraction in (0, 0.74)
//! ```
//!
//! Unknown keys, wrong types and missing keys are errors, never ignored.

pub mod schema;
mod spec;

pub use spec::{DEFAULT_REFERENCE_STIFFNESS, DEFAULT_SAMPLE_STRAIN};

use granflow_core::contact::{LawInput, Tension};
use granflow_core::Error as CoreError;
use schema::{CaseFile, Diameter, Dt};
use std::fmt;
use toml_edit::{DocumentMut, ImDocument, Item, Value};

/// A case-file error, with the position of the offending key when known.
#[derive(Debug, Clone, PartialEq)]
pub struct CaseError {
    /// The file name (or `<string>`).
    pub source: String,
    /// 1-based line and column of the key or syntax error.
    pub position: Option<(usize, usize)>,
    /// Dotted key path, when the error concerns one key.
    pub key: Option<String>,
    /// What is wrong and what is allowed.
    pub message: String,
}

impl fmt::Display for CaseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.source)?;
        if let Some((line, col)) = self.position {
            write!(f, ":{line}:{col}")?;
        }
        write!(f, ": ")?;
        if let Some(key) = &self.key {
            write!(f, "`{key}`: ")?;
        }
        f.write_str(&self.message)
    }
}

impl std::error::Error for CaseError {}

/// A loaded, validated case.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// The parsed case.
    pub file: CaseFile,
    /// The effective TOML text (the file with every `--set` applied); stored
    /// with the results so a run can be repeated exactly.
    pub text: String,
    /// Where the case came from.
    pub source: String,
}

/// Every key of the schema, as dotted paths (for `--set` and messages).
pub const KNOWN_KEYS: &[&str] = &[
    "name",
    "particles.diameter",
    "particles.diameter.distribution",
    "particles.diameter.min",
    "particles.diameter.max",
    "particles.density",
    "contact.law",
    "contact.k",
    "contact.c",
    "contact.restitution",
    "contact.a",
    "contact.alpha",
    "contact.beta",
    "contact.young",
    "contact.poisson",
    "contact.tension",
    "contact.calibration_velocity",
    "box.size_in_diameters",
    "flow.kind",
    "flow.solid_fraction",
    "flow.shear_rate",
    "flow.reference_stiffness",
    "run.strain",
    "run.dt",
    "run.dt.contact_time_fraction",
    "run.dt.of",
    "run.seed",
    "run.sample_strain",
    "run.target_relative_error",
    "run.max_overlap_over_radius",
    "run.skin",
    "run.inner_skin",
    "output.snapshots",
    "output.contact_durations",
];

/// A parser message on one line (the TOML parser splits some over several).
fn one_line(message: &str) -> String {
    message
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join("; ")
}

/// Position (1-based line, column) of byte offset `at` in `text`.
fn position(text: &str, at: usize) -> (usize, usize) {
    let before = &text[..at.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// Load a case from TOML `text` (named `source` in messages), applying
/// `overrides` of the form `dotted.key=VALUE` (VALUE in TOML syntax; a bare
/// word is taken as a string).
pub fn load_case(text: &str, source: &str, overrides: &[String]) -> Result<Case, CaseError> {
    let err = |position, key: Option<String>, message: String| CaseError {
        source: source.to_string(),
        position,
        key,
        message,
    };
    let mut doc: DocumentMut = text.parse().map_err(|e: toml_edit::TomlError| {
        let pos = e.span().map(|s| position(text, s.start));
        err(
            pos,
            None,
            format!("TOML syntax error: {}", one_line(e.message())),
        )
    })?;
    for o in overrides {
        apply_override(&mut doc, o).map_err(|m| CaseError {
            source: "--set".into(),
            position: None,
            key: None,
            message: m,
        })?;
    }
    let effective = doc.to_string();
    let file: CaseFile = toml::from_str(&effective).map_err(|e| {
        let pos = e.span().map(|s| position(&effective, s.start));
        let key = e.span().and_then(|s| key_at(&effective, s.start));
        err(pos, key, one_line(e.message()))
    })?;
    if let Err((key, message)) = validate(&file) {
        let pos = key_position(&effective, &key);
        return Err(err(pos, Some(key), message));
    }
    Ok(Case {
        file,
        text: effective,
        source: source.to_string(),
    })
}

/// Load a case file from disk (see [`load_case`]).
pub fn load_case_file(path: &std::path::Path, overrides: &[String]) -> Result<Case, CaseError> {
    let source = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| CaseError {
        source: source.clone(),
        position: None,
        key: None,
        message: format!("cannot read the case file: {e}"),
    })?;
    load_case(&text, &source, overrides)
}

/// The dotted path of the innermost key whose value contains byte offset `at`
/// (for type errors, which carry a position but no key).
fn key_at(text: &str, at: usize) -> Option<String> {
    let doc = ImDocument::parse(text.to_string()).ok()?;
    let mut table: &dyn toml_edit::TableLike = doc.as_table();
    let mut path: Vec<String> = Vec::new();
    'descend: loop {
        for (key, item) in table.iter() {
            let inside = item
                .span()
                .is_some_and(|s| s.start <= at && at < s.end.max(s.start + 1));
            let on_key = table
                .key(key)
                .and_then(|k| k.span())
                .is_some_and(|s| s.start <= at && at < s.end);
            if inside || on_key {
                path.push(key.to_string());
                match item {
                    Item::Table(t) if inside => table = t,
                    Item::Value(Value::InlineTable(t)) if inside => table = t,
                    _ => break 'descend,
                }
                continue 'descend;
            }
        }
        break;
    }
    (!path.is_empty()).then(|| path.join("."))
}

/// Position of the key at dotted `path` in `text`: the innermost key of the
/// path that exists (a missing key is reported at its table).
pub fn key_position(text: &str, path: &str) -> Option<(usize, usize)> {
    let doc = ImDocument::parse(text.to_string()).ok()?;
    let mut table: &dyn toml_edit::TableLike = doc.as_table();
    let mut found = None;
    for part in path.split('.') {
        let Some((key, item)) = table.get_key_value(part) else {
            break;
        };
        found = key
            .span()
            .or_else(|| item.span())
            .map(|s| position(text, s.start));
        match item {
            Item::Table(t) => table = t,
            Item::Value(Value::InlineTable(t)) => table = t,
            _ => break,
        }
    }
    found
}

fn apply_override(doc: &mut DocumentMut, spec: &str) -> Result<(), String> {
    let (path, raw) = spec
        .split_once('=')
        .ok_or_else(|| format!("`{spec}`: expected KEY=VALUE, e.g. flow.solid_fraction=0.5"))?;
    let path = path.trim();
    if !KNOWN_KEYS.contains(&path) {
        return Err(format!(
            "unknown key `{path}` in `{spec}`; known keys: {}",
            KNOWN_KEYS.join(", ")
        ));
    }
    let raw = raw.trim();
    let value: Value = match format!("v = {raw}").parse::<DocumentMut>() {
        Ok(d) => d["v"].as_value().cloned().ok_or("not a value")?,
        Err(_) => Value::from(raw),
    };
    let parts: Vec<&str> = path.split('.').collect();
    let (last, parents) = parts.split_last().expect("non-empty path");
    let mut table: &mut dyn toml_edit::TableLike = doc.as_table_mut();
    for p in parents {
        if table.get(p).is_none() {
            table.insert(p, Item::Table(toml_edit::Table::new()));
        }
        let item = table.get_mut(p).expect("just inserted");
        table = match item {
            Item::Table(t) => t,
            Item::Value(Value::InlineTable(t)) => t,
            _ => {
                // e.g. `run.dt.contact_time_fraction` when `run.dt` is a number.
                *item = Item::Value(Value::InlineTable(toml_edit::InlineTable::new()));
                item.as_inline_table_mut().expect("inline table")
            }
        };
    }
    table.insert(last, Item::Value(value));
    Ok(())
}

type Invalid = (String, String);

fn bad(key: &str, value: impl fmt::Display, expected: &str) -> Invalid {
    (
        key.to_string(),
        format!("invalid value {value}: expected {expected}"),
    )
}

fn positive(key: &str, v: f64) -> Result<f64, Invalid> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(bad(key, v, "a finite number > 0"))
    }
}

/// The TOML key of a core parameter name.
pub fn key_of_core_name(name: &str) -> String {
    match name {
        "k" | "c" | "a" | "restitution" | "alpha" | "beta" | "young" | "poisson" | "law"
        | "tension" => format!("contact.{name}"),
        "mass_eff" => "particles.density".into(),
        "diameter" => "particles.diameter".into(),
        "density" => "particles.density".into(),
        "solid_fraction" | "shear_rate" | "reference_stiffness" => format!("flow.{name}"),
        "dt" | "strain" | "seed" | "sample_strain" => format!("run.{name}"),
        "v0" => "contact.calibration_velocity".into(),
        other => other.to_string(),
    }
}

/// Turn a core error into (key, message).
pub fn core_invalid(e: CoreError) -> Invalid {
    match e {
        CoreError::InvalidParameter {
            name,
            value,
            allowed,
        } => (
            key_of_core_name(name),
            format!("invalid value {value}: expected {allowed}"),
        ),
        CoreError::MissingParameter { name, expected } => (
            key_of_core_name(name),
            format!("missing: expected {expected}"),
        ),
        CoreError::ConflictingParameters { name, allowed } => (
            key_of_core_name(name),
            format!("conflicting keys: give {allowed}"),
        ),
        other => ("contact".into(), other.to_string()),
    }
}

/// The mean diameter (m) of the size distribution.
pub fn mean_diameter(d: &Diameter) -> f64 {
    match d {
        Diameter::Fixed(d) => *d,
        Diameter::Distribution(u) => 0.5 * (u.min + u.max),
    }
}

/// Parse `contact.tension`.
pub fn tension(value: Option<&str>) -> Result<Tension, Invalid> {
    match value.unwrap_or("allowed") {
        "allowed" => Ok(Tension::Allowed),
        "clamped" => Ok(Tension::Clamped),
        other => Err(bad(
            "contact.tension",
            format!("\"{other}\""),
            "\"allowed\" or \"clamped\"",
        )),
    }
}

/// The contact table as core law options for the mean pair of the case.
pub fn law_input(file: &CaseFile) -> Result<LawInput, Invalid> {
    let c = &file.contact;
    Ok(LawInput {
        law: Some(c.law.clone()),
        k: c.k,
        c: c.c,
        a: c.a,
        restitution: c.restitution,
        alpha: c.alpha,
        beta: c.beta,
        young: c.young,
        poisson: c.poisson,
        mass_eff: None,
        diameter: Some(mean_diameter(&file.particles.diameter)),
        density: Some(file.particles.density),
        tension: tension(c.tension.as_deref())?,
    })
}

/// Range checks of every value, naming the key. Law parameters go through
/// the core's `LawInput` so that their messages match the CLI's.
fn validate(f: &CaseFile) -> Result<(), Invalid> {
    if f.name.trim().is_empty() {
        return Err(bad("name", "\"\"", "a non-empty name"));
    }
    match &f.particles.diameter {
        Diameter::Fixed(d) => {
            positive("particles.diameter", *d)?;
        }
        Diameter::Distribution(u) => {
            if u.distribution != "uniform" {
                return Err(bad(
                    "particles.diameter.distribution",
                    format!("\"{}\"", u.distribution),
                    "\"uniform\"",
                ));
            }
            positive("particles.diameter.min", u.min)?;
            positive("particles.diameter.max", u.max)?;
            if u.min > u.max {
                return Err(bad(
                    "particles.diameter.min",
                    u.min,
                    &format!("min <= max (max = {})", u.max),
                ));
            }
        }
    }
    positive("particles.density", f.particles.density)?;
    for (i, s) in f.box_.size_in_diameters.iter().enumerate() {
        if !(s.is_finite() && *s >= 3.0 && *s <= 1000.0) {
            return Err(bad(
                "box.size_in_diameters",
                format!("{s} (entry {i})"),
                "edge lengths between 3 and 1000 mean diameters",
            ));
        }
    }
    if f.flow.kind != "simple_shear" {
        return Err(bad(
            "flow.kind",
            format!("\"{}\"", f.flow.kind),
            "\"simple_shear\"",
        ));
    }
    let phi = f.flow.solid_fraction;
    if !(phi.is_finite() && phi > 0.0 && phi < 0.74) {
        return Err(bad(
            "flow.solid_fraction",
            phi,
            "a solid fraction in (0, 0.74)",
        ));
    }
    positive("flow.shear_rate", f.flow.shear_rate)?;
    if let Some(k) = f.flow.reference_stiffness {
        positive("flow.reference_stiffness", k)?;
    }
    if let Some(v) = f.contact.calibration_velocity {
        positive("contact.calibration_velocity", v)?;
    }
    if let Some(e) = f.contact.restitution {
        if !(e.is_finite() && e > 0.0 && e <= 1.0) {
            return Err(bad("contact.restitution", e, "a restitution in (0, 1]"));
        }
    }
    let input = law_input(f)?;
    input.mass_eff().map_err(core_invalid)?;
    // Validate the law itself (names and ranges); the damping is resolved
    // later, at the case's impact velocity.
    input.undamped_law().map_err(core_invalid)?;
    if let Some(c) = input.c {
        input.law_with_damping(c).map_err(core_invalid)?;
    }
    if [
        input.c.is_some(),
        input.a.is_some(),
        input.restitution.is_some(),
    ]
    .iter()
    .filter(|x| **x)
    .count()
        > 1
    {
        return Err((
            "contact.c".into(),
            "conflicting keys: give at most one of c, a, restitution".into(),
        ));
    }
    positive("run.strain", f.run.strain)?;
    match &f.run.dt {
        Dt::Seconds(dt) => {
            positive("run.dt", *dt)?;
        }
        Dt::Fraction(fr) => {
            let n = fr.contact_time_fraction;
            if !(n.is_finite() && n >= 5.0) {
                return Err(bad(
                    "run.dt.contact_time_fraction",
                    n,
                    "a number of steps per contact time >= 5",
                ));
            }
            if let Some(of) = &fr.of {
                if of != "linear_equivalent" && of != "law" {
                    return Err(bad(
                        "run.dt.of",
                        format!("\"{of}\""),
                        "\"linear_equivalent\" or \"law\"",
                    ));
                }
            }
        }
    }
    if let Some(s) = f.run.sample_strain {
        if !(s.is_finite() && s > 0.0 && s <= f.run.strain) {
            return Err(bad(
                "run.sample_strain",
                s,
                "a strain interval in (0, run.strain]",
            ));
        }
    }
    if let Some(t) = f.run.target_relative_error {
        if !(t.is_finite() && t > 0.0 && t < 1.0) {
            return Err(bad(
                "run.target_relative_error",
                t,
                "a relative standard error in (0, 1), e.g. 0.01",
            ));
        }
    }
    if let Some(x) = f.run.max_overlap_over_radius {
        if !(x.is_finite() && x > 0.0 && x <= 1.0) {
            return Err(bad(
                "run.max_overlap_over_radius",
                x,
                "a fraction of the smaller radius in (0, 1] (default 0.5)",
            ));
        }
    }
    match &f.run.skin {
        Some(schema::Skin::Fixed(x)) if !(x.is_finite() && *x > 0.0 && *x <= 1.0) => {
            return Err(bad("run.skin", x, "\"auto\" or a fraction of D in (0, 1]"));
        }
        Some(schema::Skin::Named(name)) if name != "auto" => {
            return Err(bad(
                "run.skin",
                format!("{name:?}"),
                "\"auto\" or a fraction of D in (0, 1]",
            ));
        }
        _ => {}
    }
    const INNER: &str = "\"off\" or a fraction of D in (0, 1] (default 0.05)";
    match &f.run.inner_skin {
        Some(schema::Skin::Fixed(x)) if !(x.is_finite() && *x > 0.0 && *x <= 1.0) => {
            return Err(bad("run.inner_skin", x, INNER));
        }
        Some(schema::Skin::Named(name)) if name != "off" => {
            return Err(bad("run.inner_skin", format!("{name:?}"), INNER));
        }
        _ => {}
    }
    if let Some(n) = f.output.snapshots {
        if n > 10_000 {
            return Err(bad("output.snapshots", n, "at most 10000 snapshots"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"name = "t"
[particles]
diameter = { distribution = "uniform", min = 0.009, max = 0.011 }
density = 1000.0
[contact]
law = "linear"
k = 1.0e4
c = 0.52
[box]
size_in_diameters = [10, 10, 10]
[flow]
kind = "simple_shear"
solid_fraction = 0.6
shear_rate = 0.01
[run]
strain = 50.0
dt = { contact_time_fraction = 50 }
seed = 1
"#;

    #[test]
    fn good_case_loads() {
        let c = load_case(GOOD, "good.toml", &[]).unwrap();
        assert_eq!(c.file.flow.solid_fraction, 0.6);
    }

    #[test]
    fn every_known_key_can_be_set() {
        // Values that are valid for each key, so a failure means the key list
        // and the schema disagree.
        let value = |k: &str| match k {
            "name" => "\"x\"",
            "particles.diameter" => "0.01",
            "particles.diameter.distribution" => "\"uniform\"",
            "contact.law" => "\"linear\"",
            "contact.tension" => "\"clamped\"",
            "box.size_in_diameters" => "[8, 8, 8]",
            "flow.kind" => "\"simple_shear\"",
            "flow.solid_fraction" => "0.5",
            "run.dt" => "1e-5",
            "run.dt.contact_time_fraction" => "40",
            "run.dt.of" => "\"law\"",
            "run.seed" => "3",
            "run.skin" => "\"auto\"",
            "run.inner_skin" => "\"off\"",
            "output.snapshots" => "2",
            "output.contact_durations" => "false",
            "contact.alpha" => "1",
            "contact.beta" => "0",
            "contact.restitution" | "contact.a" | "contact.young" | "contact.poisson" => "",
            _ => "0.01",
        };
        for key in KNOWN_KEYS {
            let v = value(key);
            if v.is_empty() {
                continue; // conflicts with c/k in the base case; covered below
            }
            let r = load_case(GOOD, "good.toml", &[format!("{key}={v}")]);
            assert!(r.is_ok(), "{key}={v}: {:?}", r.err().map(|e| e.to_string()));
        }
        let r = load_case(
            GOOD,
            "g",
            &["contact.c=0".into(), "contact.restitution=0.6".into()],
        );
        assert!(r
            .unwrap_err()
            .to_string()
            .contains("at most one of c, a, restitution"));
    }

    #[test]
    fn errors_name_the_key_and_line() {
        let e = load_case(GOOD, "g.toml", &["flow.solid_fraction=0.8".into()]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "g.toml:13:1: `flow.solid_fraction`: invalid value 0.8: expected a solid fraction in (0, 0.74)"
        );
        let text = GOOD.replace("shear_rate = 0.01", "shear_rat = 0.01");
        let e = load_case(&text, "g.toml", &[]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("g.toml:14:1: `flow.shear_rat`: unknown field `shear_rat`"),
            "{e}"
        );
        let e = load_case(GOOD, "g.toml", &["flow.solid_fractio=0.5".into()]).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("--set: unknown key `flow.solid_fractio`"),
            "{e}"
        );
        let e = load_case(GOOD, "g.toml", &["contact.k=-3".into()]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "g.toml:7:1: `contact.k`: invalid value -3: expected a finite number > 0"
        );
    }
}
