//! `granflow sweep SWEEP.toml [--out DIR] [--jobs N] [--quiet]`: a grid of
//! cases over any keys of one or more base cases (DESIGN.md §2.1; format and
//! result files: docs/sweeps.md).
//!
//! ```toml
//! base = "linear.toml"          # or: bases = ["linear.toml", "hertz-quarter.toml"]
//! name = "ji-shen-2006-linear"
//! [grid]                        # the cartesian product of these --set values
//! "flow.solid_fraction" = [0.40, 0.60]
//! "flow.shear_rate" = [1e-2, 1e-1]
//! [set]                         # optional fixed overrides for every case
//! "run.strain" = 50.0
//! ```
//!
//! Every case is loaded and checked down to the engine spec before anything
//! runs; a bad sweep prints one line naming the key and exits with status 2.
//! The cases then run `--jobs` at a time, each on its own one-thread rayon
//! pool, into `DIR/cases/<case-id>/` through the same [`run_case`] as
//! `granflow run`, next to the effective case TOML (`case.toml`). A rerun
//! skips the cases whose `summary.json` says `completed` for the same
//! `case.toml`, continues unfinished ones from their checkpoint
//! (`checkpoint.gfck`, written every `--checkpoint-every` seconds and on
//! SIGINT/SIGTERM) and starts the others afresh. After every finished case, and at the
//! end, `DIR/results.csv` and `DIR/results.json` are rewritten (through a
//! temporary file and a rename): one row per case, so a killed sweep leaves a
//! valid table. A failed case is recorded with its error and the others go on;
//! the exit status is then 1.

use crate::error::CliError;
use crate::output::{write_atomic, GRANFLOW_VERSION};
use crate::progress::format_duration;
use crate::run::{
    dir_name, prepare_dir, remove_if_present, run_case, thread_count, Checkpointing, PreparedCase,
    Report, DEFAULT_CHECKPOINT_SECONDS,
};
use clap::Args;
use granflow_config::{CaseError, KNOWN_KEYS};
use serde::de::{DeserializeSeed, Deserializer, MapAccess, SeqAccess, Visitor};
use serde_json::Value as Json;
use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};
use toml_edit::{ImDocument, Item, TableLike, Value};

/// The top-level keys of a sweep file.
pub const SWEEP_KEYS: &[&str] = &["name", "base", "bases", "grid", "set"];

/// Interval between two redraws of the sweep progress line.
const REFRESH: Duration = Duration::from_millis(500);

/// Columns of the results table before the grid values.
const LEADING: &[&str] = &["case_id", "base"];
/// Columns of the results table after the grid values.
const STATUS: &[&str] = &["status", "error"];
/// Fields of `summary.json` already given by the leading columns.
const SKIPPED_SUMMARY_FIELDS: &[&str] = &["case", "status", "error"];

/// `granflow sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    /// The sweep file (TOML; see docs/sweeps.md and configs/ji-shen-2006/sweep.toml).
    sweep: PathBuf,
    /// Output directory [default: sweeps/<sweep name>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Cases run at once, each on one thread [default: all cores].
    #[arg(long, value_name = "N")]
    jobs: Option<usize>,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
    /// Wall time in seconds between checkpoints of each running case (0: only on SIGINT/SIGTERM).
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_CHECKPOINT_SECONDS)]
    checkpoint_every: f64,
}

/// Options of [`run_sweep`].
#[derive(Debug, Clone, Default)]
pub struct SweepOptions {
    /// Output directory [default: `sweeps/<sweep name>`].
    pub out: Option<PathBuf>,
    /// Cases run at once [default: all cores].
    pub jobs: Option<usize>,
    /// Draw the progress line on stderr (on a terminal only).
    pub progress: bool,
    /// Print one line on stderr for each failed case.
    pub messages: bool,
    /// Wall time between two checkpoints of a running case (None: only on
    /// SIGINT/SIGTERM). An unfinished case with a checkpoint and the same
    /// `case.toml` resumes from it on the next run of the sweep.
    pub checkpoint_every: Option<Duration>,
}

/// What a sweep did.
#[derive(Debug, Clone)]
pub struct SweepOutcome {
    /// The sweep name.
    pub name: String,
    /// The output directory.
    pub dir: PathBuf,
    /// `DIR/results.csv`.
    pub results_csv: PathBuf,
    /// `DIR/results.json`.
    pub results_json: PathBuf,
    /// Cases in the grid.
    pub cases: usize,
    /// Cases completed (run now or reused).
    pub completed: usize,
    /// Completed cases reused from an earlier run of the sweep.
    pub reused: usize,
    /// Failed cases: their ids and errors.
    pub failures: Vec<(String, String)>,
    /// Wall-clock seconds of this invocation.
    pub wall_seconds: f64,
}

/// 1-based line and column of a key in the sweep file.
type Position = Option<(usize, usize)>;
/// Flattened `summary.json` fields, in document order.
type Fields = Vec<(String, Json)>;

/// One value of a grid axis.
#[derive(Debug, Clone)]
struct AxisValue {
    /// TOML text, as given to `--set`.
    toml: String,
    /// The value in the results table.
    json: Json,
    /// The value in the case id.
    label: String,
}

/// One key of `[grid]` with its values.
#[derive(Debug, Clone)]
struct Axis {
    key: String,
    /// The name of the key in case ids (its last segment, or the whole key
    /// when two axes share a last segment).
    short: String,
    values: Vec<AxisValue>,
    position: Option<(usize, usize)>,
}

/// A base case of the sweep.
#[derive(Debug, Clone)]
struct Base {
    /// As written in the sweep file.
    written: String,
    /// Relative to the sweep file's folder.
    path: PathBuf,
    /// The case-id prefix: the file stem.
    stem: String,
    position: Option<(usize, usize)>,
}

/// A parsed sweep file.
#[derive(Debug, Clone)]
struct SweepFile {
    source: String,
    text: String,
    name: String,
    bases: Vec<Base>,
    axes: Vec<Axis>,
    /// `[set]`: key, TOML text, position.
    set: Vec<(String, String, Position)>,
}

/// One validated case of a sweep.
#[derive(Debug, Clone)]
struct SweepCase {
    id: String,
    base: String,
    /// The grid values, in axis order.
    grid: Vec<Json>,
    prepared: PreparedCase,
}

/// A row of the results table.
#[derive(Debug, Clone)]
struct Row {
    status: &'static str,
    error: Option<String>,
    /// The flattened `summary.json` fields (none before the case ran or when
    /// it failed before measuring).
    summary: Vec<(String, Json)>,
}

impl Row {
    fn pending() -> Self {
        Row {
            status: "pending",
            error: None,
            summary: Vec::new(),
        }
    }
}

/// Run `granflow sweep`.
pub fn sweep(args: &SweepArgs) -> Result<(), CliError> {
    let o = run_sweep(
        &args.sweep,
        &SweepOptions {
            out: args.out.clone(),
            jobs: args.jobs,
            progress: !args.quiet,
            messages: true,
            checkpoint_every: Checkpointing::from_seconds(args.checkpoint_every, true)?.every,
        },
    )?;
    println!(
        "sweep         {} ({} cases: {} completed, {} reused, {} failed) in {}",
        o.name,
        o.cases,
        o.completed,
        o.reused,
        o.failures.len(),
        format_duration(o.wall_seconds)
    );
    println!("results       {}", o.results_csv.display());
    println!("              {}", o.results_json.display());
    if o.failures.is_empty() {
        Ok(())
    } else {
        Err(CliError::Failed(format!(
            "{} of {} cases failed (first: {}: {}); see {}",
            o.failures.len(),
            o.cases,
            o.failures[0].0,
            o.failures[0].1,
            o.results_csv.display()
        )))
    }
}

/// Run the sweep in file `path`: validate every case, run the unfinished
/// ones, write the results table. Failed cases are reported in
/// [`SweepOutcome::failures`], not as an error; bad input is
/// [`CliError::Usage`].
pub fn run_sweep(path: &Path, options: &SweepOptions) -> Result<SweepOutcome, CliError> {
    let start = Instant::now();
    let file = parse_sweep(path)?;
    let cases = expand(&file)?;
    let jobs = thread_count(options.jobs, "--jobs")?;
    let dir = options
        .out
        .clone()
        .unwrap_or_else(|| Path::new("sweeps").join(dir_name(&file.name)));
    prepare_dir(&dir)?;
    let cases_dir = dir.join("cases");
    std::fs::create_dir_all(&cases_dir)
        .map_err(|e| CliError::Usage(format!("cannot create {}: {e}", cases_dir.display())))?;
    write_atomic(&dir.join("sweep.toml"), &file.text)?;

    // Reuse what an earlier run finished.
    let mut rows: Vec<Row> = cases
        .iter()
        .map(|c| {
            reusable(&cases_dir.join(&c.id), &c.prepared.case.text).unwrap_or_else(Row::pending)
        })
        .collect();
    let reused = rows.iter().filter(|r| r.status == "completed").count();
    let mut todo: Vec<usize> = (0..cases.len())
        .filter(|&i| rows[i].status != "completed")
        .collect();
    // Longest first, so that the last cases to finish are short ones.
    todo.sort_by(|&a, &b| {
        let (ca, cb) = (
            cases[a].prepared.particle_steps(),
            cases[b].prepared.particle_steps(),
        );
        cb.total_cmp(&ca).then(a.cmp(&b))
    });
    let tables = Tables {
        file: &file,
        cases: &cases,
        dir: &dir,
    };
    tables.write(&rows)?;

    let mut bar = SweepBar::new(
        options.progress,
        cases.len(),
        reused,
        todo.iter()
            .map(|&i| cases[i].prepared.particle_steps())
            .sum(),
    );
    let mut failures: Vec<(usize, String)> = Vec::new();
    let jobs = jobs.min(todo.len()).max(1);
    let next = AtomicUsize::new(0);
    let (tx, rx) = mpsc::channel::<Event>();
    let mut table_error = None;
    std::thread::scope(|s| {
        for _ in 0..jobs {
            let tx = tx.clone();
            let (next, todo, cases, cases_dir) = (&next, &todo, &cases, &cases_dir);
            s.spawn(move || {
                let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build();
                loop {
                    // After SIGINT/SIGTERM no new case starts; running ones
                    // save what they measured and are redone on resume.
                    if crate::signals::interrupted() {
                        break;
                    }
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&i) = todo.get(k) else { break };
                    if tx.send(Event::Started(i)).is_err() {
                        break;
                    }
                    let result = match &pool {
                        Ok(pool) => run_one(
                            pool,
                            &cases[i],
                            &cases_dir.join(&cases[i].id),
                            options.checkpoint_every,
                        ),
                        Err(e) => Err(format!("cannot start a worker thread: {e}")),
                    };
                    if tx.send(Event::Finished(i, result)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        loop {
            match rx.recv_timeout(REFRESH) {
                Ok(Event::Started(i)) => {
                    rows[i].status = "running";
                    bar.running += 1;
                }
                Ok(Event::Finished(i, result)) => {
                    bar.running -= 1;
                    bar.done_weight += cases[i].prepared.particle_steps();
                    let case_dir = cases_dir.join(&cases[i].id);
                    let summary = read_summary(&case_dir);
                    let row = match (result, summary) {
                        (Ok(()), Some((_, fields))) => Row {
                            status: "completed",
                            error: None,
                            summary: fields,
                        },
                        (Ok(()), None) => Row {
                            status: "failed",
                            error: Some("summary.json was not written".into()),
                            summary: Vec::new(),
                        },
                        (Err(e), summary) => {
                            let (error, fields) = match summary {
                                Some((error, fields)) => (error.unwrap_or(e), fields),
                                None => (e, Vec::new()),
                            };
                            Row {
                                status: "failed",
                                error: Some(error),
                                summary: fields,
                            }
                        }
                    };
                    if row.status == "failed" {
                        bar.failed += 1;
                        let error = row.error.clone().unwrap_or_default();
                        if options.messages {
                            bar.clear();
                            eprintln!("case {} failed: {error}", cases[i].id);
                        }
                        failures.push((i, error));
                    } else {
                        bar.done += 1;
                    }
                    rows[i] = row;
                    if let Err(e) = tables.write(&rows) {
                        table_error.get_or_insert(e);
                    }
                }
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => break,
            }
            bar.draw();
        }
    });
    bar.clear();
    if let Some(e) = table_error {
        return Err(e);
    }
    tables.write(&rows)?;
    failures.sort_by_key(|f| f.0);
    let paths = tables.paths();
    Ok(SweepOutcome {
        name: file.name.clone(),
        dir: dir.clone(),
        results_csv: paths.0,
        results_json: paths.1,
        cases: cases.len(),
        completed: rows.iter().filter(|r| r.status == "completed").count(),
        reused,
        failures: failures
            .into_iter()
            .map(|(i, e)| (cases[i].id.clone(), e))
            .collect(),
        wall_seconds: start.elapsed().as_secs_f64(),
    })
}

/// Messages from the workers.
enum Event {
    Started(usize),
    Finished(usize, Result<(), String>),
}

/// Run one case into `dir` on `pool`: the effective TOML goes to
/// `case.toml` first, an old `summary.json` is removed. A checkpoint left by
/// an earlier run of the same `case.toml` is resumed.
fn run_one(
    pool: &rayon::ThreadPool,
    case: &SweepCase,
    dir: &Path,
    checkpoint_every: Option<Duration>,
) -> Result<(), String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let same_case = std::fs::read_to_string(dir.join("case.toml"))
        .is_ok_and(|stored| stored == case.prepared.case.text);
    let checkpointing = Checkpointing {
        every: checkpoint_every,
        resume: same_case,
    };
    remove_if_present(&dir.join("summary.json")).map_err(|e| e.to_string())?;
    write_atomic(&dir.join("case.toml"), &case.prepared.case.text).map_err(|e| e.to_string())?;
    let report = Report {
        progress: false,
        summary: false,
    };
    let spec = case.prepared.spec.clone();
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        pool.install(|| run_case(&case.prepared.case, spec, dir, report, checkpointing))
    }));
    match run {
        Ok(Ok(())) => Ok(()),
        Ok(Err(e)) => Err(e.to_string()),
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(format!("internal error (panic): {what}"))
        }
    }
}

/// The row of a case finished earlier with the same effective TOML.
fn reusable(dir: &Path, text: &str) -> Option<Row> {
    let stored = std::fs::read_to_string(dir.join("case.toml")).ok()?;
    if stored != text {
        return None;
    }
    let (error, summary) = read_summary(dir)?;
    let completed = summary
        .iter()
        .any(|(k, v)| k == "status" && v.as_str() == Some("completed"));
    completed.then(|| Row {
        status: "completed",
        error,
        summary: summary
            .into_iter()
            .filter(|(k, _)| !SKIPPED_SUMMARY_FIELDS.contains(&k.as_str()))
            .collect(),
    })
}

/// The error and the flattened fields of `dir/summary.json` (with
/// `status`), when it exists and parses.
fn read_summary(dir: &Path) -> Option<(Option<String>, Fields)> {
    let text = std::fs::read_to_string(dir.join("summary.json")).ok()?;
    let fields = flatten_json(&text).ok()?;
    let error = fields
        .iter()
        .find(|(k, _)| k == "error")
        .and_then(|(_, v)| v.as_str().map(String::from));
    Some((error, fields))
}

/// Flatten a JSON object into `(name, value)` pairs in document order:
/// nested keys are joined with `_`; an object `{mean, std_err}` under `x`
/// gives `x` and `x_err`; array elements are `x_0`, `x_1`, ...
pub fn flatten_json(text: &str) -> Result<Vec<(String, Json)>, serde_json::Error> {
    let mut out = Vec::new();
    let mut de = serde_json::Deserializer::from_str(text);
    Flatten {
        prefix: String::new(),
        out: &mut out,
    }
    .deserialize(&mut de)?;
    de.end()?;
    Ok(out)
}

/// The flattening visitor of [`flatten_json`].
struct Flatten<'a> {
    prefix: String,
    out: &'a mut Vec<(String, Json)>,
}

impl Flatten<'_> {
    fn leaf<E>(self, v: Json) -> Result<(), E> {
        self.out.push((self.prefix, v));
        Ok(())
    }
}

fn child_name(prefix: &str, key: &str) -> String {
    match key {
        "mean" if !prefix.is_empty() => prefix.to_string(),
        "std_err" if !prefix.is_empty() => format!("{prefix}_err"),
        _ if prefix.is_empty() => key.to_string(),
        _ => format!("{prefix}_{key}"),
    }
}

impl<'de> DeserializeSeed<'de> for Flatten<'_> {
    type Value = ();
    fn deserialize<D: Deserializer<'de>>(self, d: D) -> Result<(), D::Error> {
        d.deserialize_any(self)
    }
}

impl<'de> Visitor<'de> for Flatten<'_> {
    type Value = ();
    fn expecting(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("a JSON value")
    }
    fn visit_bool<E>(self, v: bool) -> Result<(), E> {
        self.leaf(Json::Bool(v))
    }
    fn visit_i64<E>(self, v: i64) -> Result<(), E> {
        self.leaf(Json::from(v))
    }
    fn visit_u64<E>(self, v: u64) -> Result<(), E> {
        self.leaf(Json::from(v))
    }
    fn visit_f64<E>(self, v: f64) -> Result<(), E> {
        self.leaf(serde_json::Number::from_f64(v).map_or(Json::Null, Json::Number))
    }
    fn visit_str<E>(self, v: &str) -> Result<(), E> {
        self.leaf(Json::String(v.to_string()))
    }
    fn visit_unit<E>(self) -> Result<(), E> {
        self.leaf(Json::Null)
    }
    fn visit_none<E>(self) -> Result<(), E> {
        self.leaf(Json::Null)
    }
    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<(), A::Error> {
        let Flatten { prefix, out } = self;
        while let Some(key) = map.next_key::<String>()? {
            map.next_value_seed(Flatten {
                prefix: child_name(&prefix, &key),
                out: &mut *out,
            })?;
        }
        Ok(())
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<(), A::Error> {
        let Flatten { prefix, out } = self;
        let mut i = 0usize;
        while seq
            .next_element_seed(Flatten {
                prefix: child_name(&prefix, &i.to_string()),
                out: &mut *out,
            })?
            .is_some()
        {
            i += 1;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------- parsing

/// 1-based line and column of byte offset `at` in `text`.
fn line_col(text: &str, at: usize) -> (usize, usize) {
    let before = &text[..at.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let col = before
        .rfind('\n')
        .map_or(before.len(), |i| before.len() - i - 1)
        + 1;
    (line, col)
}

/// The value's TOML text without surrounding whitespace or comments.
fn toml_text(v: &Value) -> String {
    v.clone().decorated("", "").to_string()
}

/// A TOML value as JSON (for the results table).
fn to_json(v: &Value) -> Json {
    match v {
        Value::String(s) => Json::String(s.value().clone()),
        Value::Integer(i) => Json::from(*i.value()),
        Value::Float(f) => {
            serde_json::Number::from_f64(*f.value()).map_or(Json::Null, Json::Number)
        }
        Value::Boolean(b) => Json::Bool(*b.value()),
        Value::Datetime(d) => Json::String(d.value().to_string()),
        Value::Array(a) => Json::Array(a.iter().map(to_json).collect()),
        Value::InlineTable(t) => {
            Json::Object(t.iter().map(|(k, v)| (k.to_string(), to_json(v))).collect())
        }
    }
}

/// A TOML value as a short file-name-safe label (for case ids).
fn label(v: &Value) -> String {
    let raw = match v {
        Value::String(s) => s.value().clone(),
        Value::Integer(i) => i.value().to_string(),
        Value::Float(f) => f.value().to_string(),
        Value::Boolean(b) => b.value().to_string(),
        Value::Datetime(d) => d.value().to_string(),
        Value::Array(a) => a.iter().map(label).collect::<Vec<_>>().join("x"),
        Value::InlineTable(t) => t
            .iter()
            .map(|(k, v)| format!("{k}-{}", label(v)))
            .collect::<Vec<_>>()
            .join("_"),
    };
    dir_name(&raw)
}

/// Parse and check the sweep file itself (the cases are checked by
/// [`expand`]).
fn parse_sweep(path: &Path) -> Result<SweepFile, CliError> {
    let source = path.display().to_string();
    let usage = |position, key: Option<String>, message: String| {
        CliError::Usage(
            CaseError {
                source: source.clone(),
                position,
                key,
                message,
            }
            .to_string(),
        )
    };
    let text = std::fs::read_to_string(path)
        .map_err(|e| usage(None, None, format!("cannot read the sweep file: {e}")))?;
    let doc = ImDocument::parse(text.clone()).map_err(|e| {
        usage(
            e.span().map(|s| line_col(&text, s.start)),
            None,
            format!("TOML syntax error: {}", e.message().trim()),
        )
    })?;
    let root = doc.as_table();
    let key_pos = |t: &dyn TableLike, k: &str| {
        t.key(k)
            .and_then(|k| k.span())
            .map(|s| line_col(&text, s.start))
    };
    for (k, _) in root.iter() {
        if !SWEEP_KEYS.contains(&k) {
            return Err(usage(
                key_pos(root, k),
                Some(k.to_string()),
                format!(
                    "unknown sweep key; expected one of {}",
                    SWEEP_KEYS.join(", ")
                ),
            ));
        }
    }
    let string_of = |item: &Item| item.as_value().and_then(|v| v.as_str()).map(String::from);
    let name = match root.get("name") {
        None => path
            .file_stem()
            .map_or("sweep".into(), |s| s.to_string_lossy().into_owned()),
        Some(item) => string_of(item).ok_or_else(|| {
            usage(
                key_pos(root, "name"),
                Some("name".into()),
                "expected a string".into(),
            )
        })?,
    };
    let folder = path.parent().unwrap_or(Path::new(""));
    let mut bases = Vec::new();
    let mut add_base = |written: String, position| {
        let path = folder.join(&written);
        let stem = dir_name(
            &path
                .file_stem()
                .map_or("case".into(), |s| s.to_string_lossy().into_owned()),
        );
        bases.push(Base {
            written,
            path,
            stem,
            position,
        });
    };
    match (root.get("base"), root.get("bases")) {
        (Some(_), Some(_)) => {
            return Err(usage(
                key_pos(root, "bases"),
                Some("bases".into()),
                "give either `base` or `bases`, not both".into(),
            ))
        }
        (None, None) => {
            return Err(usage(
                None,
                Some("base".into()),
                "missing: the base case file, e.g. base = \"linear.toml\" (or bases = [...])"
                    .into(),
            ))
        }
        (Some(item), None) => {
            let b = string_of(item).ok_or_else(|| {
                usage(
                    key_pos(root, "base"),
                    Some("base".into()),
                    "expected a path string, e.g. \"linear.toml\"".into(),
                )
            })?;
            add_base(b, key_pos(root, "base"));
        }
        (None, Some(item)) => {
            let bad = || {
                usage(
                    key_pos(root, "bases"),
                    Some("bases".into()),
                    "expected a non-empty array of path strings".into(),
                )
            };
            let list = item.as_array().filter(|a| !a.is_empty()).ok_or_else(bad)?;
            for v in list.iter() {
                add_base(
                    v.as_str().ok_or_else(bad)?.to_string(),
                    key_pos(root, "bases"),
                );
            }
        }
    }
    let table_of = |name: &str| -> Result<Option<&dyn TableLike>, CliError> {
        match root.get(name) {
            None => Ok(None),
            Some(item) => item.as_table_like().map(Some).ok_or_else(|| {
                usage(
                    key_pos(root, name),
                    Some(name.into()),
                    format!("expected a table [{name}] of \"dotted.key\" = value"),
                )
            }),
        }
    };
    let known = |table: &str, t: &dyn TableLike, k: &str| {
        if KNOWN_KEYS.contains(&k) {
            Ok(())
        } else {
            Err(usage(
                key_pos(t, k),
                Some(format!("{table}.\"{k}\"")),
                format!("unknown case key; known keys: {}", KNOWN_KEYS.join(", ")),
            ))
        }
    };
    let mut set = Vec::new();
    if let Some(t) = table_of("set")? {
        for (k, item) in t.iter() {
            known("set", t, k)?;
            let v = item.as_value().ok_or_else(|| {
                usage(
                    key_pos(t, k),
                    Some(format!("set.\"{k}\"")),
                    "expected a value (quote dotted keys: \"run.strain\" = 50.0)".into(),
                )
            })?;
            set.push((k.to_string(), toml_text(v), key_pos(t, k)));
        }
    }
    let mut axes: Vec<Axis> = Vec::new();
    if let Some(t) = table_of("grid")? {
        for (k, item) in t.iter() {
            known("grid", t, k)?;
            let bad =
                |message: String| usage(key_pos(t, k), Some(format!("grid.\"{k}\"")), message);
            if set.iter().any(|s| s.0 == k) {
                return Err(bad("given in both [grid] and [set]".into()));
            }
            let list = item
                .as_array()
                .filter(|a| !a.is_empty())
                .ok_or_else(|| bad("expected a non-empty array of values".into()))?;
            let values: Vec<AxisValue> = list
                .iter()
                .map(|v| AxisValue {
                    toml: toml_text(v),
                    json: to_json(v),
                    label: label(v),
                })
                .collect();
            for (i, v) in values.iter().enumerate() {
                if values[..i].iter().any(|w| w.label == v.label) {
                    return Err(bad(format!("value {} is listed twice", v.toml)));
                }
            }
            axes.push(Axis {
                key: k.to_string(),
                short: k.rsplit('.').next().unwrap_or(k).to_string(),
                values,
                position: key_pos(t, k),
            });
        }
    }
    let shorts: Vec<String> = axes.iter().map(|a| a.short.clone()).collect();
    for a in &mut axes {
        if shorts.iter().filter(|s| **s == a.short).count() > 1 {
            a.short = a.key.clone();
        }
    }
    for (i, b) in bases.iter().enumerate() {
        if bases[..i].iter().any(|c| c.stem == b.stem) {
            return Err(usage(
                b.position,
                Some("bases".into()),
                format!("two base files named {} (case ids would clash)", b.stem),
            ));
        }
    }
    Ok(SweepFile {
        source,
        text,
        name,
        bases,
        axes,
        set,
    })
}

/// Every case of the sweep, loaded and checked down to the engine spec; the
/// first bad one is a usage error naming the sweep key (or the base file's).
fn expand(file: &SweepFile) -> Result<Vec<SweepCase>, CliError> {
    let sets_name =
        file.set.iter().any(|s| s.0 == "name") || file.axes.iter().any(|a| a.key == "name");
    let n_points: usize = file.axes.iter().map(|a| a.values.len()).product();
    let mut cases = Vec::with_capacity(file.bases.len() * n_points);
    for base in &file.bases {
        for point in 0..n_points {
            // Mixed radix: the first axis varies slowest.
            let mut rest = point;
            let mut picks = vec![0usize; file.axes.len()];
            for (a, axis) in file.axes.iter().enumerate().rev() {
                picks[a] = rest % axis.values.len();
                rest /= axis.values.len();
            }
            let mut id = base.stem.clone();
            for (axis, &p) in file.axes.iter().zip(&picks) {
                id.push_str(&format!("__{}={}", axis.short, axis.values[p].label));
            }
            let mut overrides: Vec<String> = file
                .set
                .iter()
                .map(|(k, v, _)| format!("{k}={v}"))
                .collect();
            overrides.extend(
                file.axes
                    .iter()
                    .zip(&picks)
                    .map(|(axis, &p)| format!("{}={}", axis.key, axis.values[p].toml)),
            );
            if !sets_name {
                let name = toml_edit::Value::from(format!("{}/{id}", file.name));
                overrides.push(format!("name={}", toml_text(&name)));
            }
            let prepared = PreparedCase::load(&base.path, &overrides)
                .map_err(|e| case_error(file, base, &picks, &id, e))?;
            cases.push(SweepCase {
                id,
                base: base.written.clone(),
                grid: file
                    .axes
                    .iter()
                    .zip(&picks)
                    .map(|(axis, &p)| axis.values[p].json.clone())
                    .collect(),
                prepared,
            });
        }
    }
    Ok(cases)
}

/// A case error as one line naming the sweep key that caused it, when a
/// grid or set key did.
fn case_error(file: &SweepFile, base: &Base, picks: &[usize], id: &str, e: CaseError) -> CliError {
    let concerns = |key: &str| {
        e.key.as_deref().is_some_and(|k| {
            k == key || k.starts_with(&format!("{key}.")) || key.starts_with(&format!("{k}."))
        })
    };
    let at = |pos: Option<(usize, usize)>| match pos {
        Some((l, c)) => format!("{}:{l}:{c}", file.source),
        None => file.source.clone(),
    };
    for (axis, &p) in file.axes.iter().zip(picks) {
        if concerns(&axis.key) {
            return CliError::Usage(format!(
                "{}: `grid.\"{}\"`: value {} (case {id}): {}",
                at(axis.position),
                axis.key,
                axis.values[p].toml,
                e.message
            ));
        }
    }
    for (key, value, pos) in &file.set {
        if concerns(key) {
            return CliError::Usage(format!(
                "{}: `set.\"{key}\"`: value {value} (case {id}): {}",
                at(*pos),
                e.message
            ));
        }
    }
    if e.key.is_none() && e.position.is_none() && e.source == base.path.display().to_string() {
        // The base file cannot be read.
        let key = if file.bases.len() > 1 {
            "bases"
        } else {
            "base"
        };
        return CliError::Usage(format!(
            "{}: `{key}`: {}: {}",
            at(base.position),
            base.path.display(),
            e.message
        ));
    }
    CliError::Usage(format!("{}: case {id}: {e}", file.source))
}

// ---------------------------------------------------------------- tables

/// Writer of `results.csv` and `results.json`.
struct Tables<'a> {
    file: &'a SweepFile,
    cases: &'a [SweepCase],
    dir: &'a Path,
}

impl Tables<'_> {
    fn paths(&self) -> (PathBuf, PathBuf) {
        (self.dir.join("results.csv"), self.dir.join("results.json"))
    }

    /// The columns and the rows (every row has every column).
    fn table(&self, rows: &[Row]) -> (Vec<String>, Vec<Vec<Json>>) {
        let mut summary_cols: Vec<String> = Vec::new();
        for r in rows {
            merge_columns(&mut summary_cols, r.summary.iter().map(|(k, _)| k.as_str()));
        }
        summary_cols.retain(|c| !SKIPPED_SUMMARY_FIELDS.contains(&c.as_str()));
        let mut columns: Vec<String> = LEADING.iter().map(|s| s.to_string()).collect();
        columns.extend(self.file.axes.iter().map(|a| a.key.clone()));
        columns.extend(STATUS.iter().map(|s| s.to_string()));
        columns.extend(summary_cols.iter().cloned());
        columns.push("case_dir".into());
        let table = self
            .cases
            .iter()
            .zip(rows)
            .map(|(c, r)| {
                let mut v = vec![Json::String(c.id.clone()), Json::String(c.base.clone())];
                v.extend(c.grid.iter().cloned());
                v.push(Json::String(r.status.into()));
                v.push(r.error.clone().map_or(Json::Null, Json::String));
                v.extend(summary_cols.iter().map(|col| {
                    r.summary
                        .iter()
                        .find(|(k, _)| k == col)
                        .map_or(Json::Null, |(_, v)| v.clone())
                }));
                v.push(Json::String(format!("cases/{}", c.id)));
                v
            })
            .collect();
        (columns, table)
    }

    /// Rewrite both files (each through a temporary file and a rename).
    fn write(&self, rows: &[Row]) -> Result<(), CliError> {
        let (columns, table) = self.table(rows);
        let (csv_path, json_path) = self.paths();
        let mut csv = columns
            .iter()
            .map(|c| csv_field(c))
            .collect::<Vec<_>>()
            .join(",");
        csv.push('\n');
        for row in &table {
            let fields: Vec<String> = row.iter().map(csv_value).collect();
            csv.push_str(&fields.join(","));
            csv.push('\n');
        }
        write_atomic(&csv_path, &csv)?;
        let js = |v: &Json| serde_json::to_string(v).unwrap_or_else(|_| "null".into());
        let mut json = String::from("{\n");
        json.push_str(&format!(
            "  \"sweep\": {},\n",
            js(&Json::from(self.file.name.as_str()))
        ));
        json.push_str(&format!(
            "  \"source\": {},\n",
            js(&Json::from(self.file.source.as_str()))
        ));
        json.push_str(&format!(
            "  \"granflow_version\": {},\n",
            js(&Json::from(GRANFLOW_VERSION))
        ));
        json.push_str(&format!(
            "  \"grid\": {},\n",
            js(&Json::from(
                self.file
                    .axes
                    .iter()
                    .map(|a| a.key.clone())
                    .collect::<Vec<_>>()
            ))
        ));
        json.push_str(&format!(
            "  \"columns\": {},\n",
            js(&Json::from(columns.clone()))
        ));
        json.push_str("  \"rows\": [");
        for (i, row) in table.iter().enumerate() {
            let fields: Vec<String> = columns
                .iter()
                .zip(row)
                .map(|(c, v)| format!("{}: {}", js(&Json::from(c.as_str())), js(v)))
                .collect();
            json.push_str(if i == 0 { "\n    {" } else { ",\n    {" });
            json.push_str(&fields.join(", "));
            json.push('}');
        }
        json.push_str(if table.is_empty() {
            "]\n}\n"
        } else {
            "\n  ]\n}\n"
        });
        write_atomic(&json_path, &json)
    }
}

/// Add the `names` not yet in `columns`, each right after the previous name
/// of the same row (so that optional fields keep their place).
fn merge_columns<'a>(columns: &mut Vec<String>, names: impl Iterator<Item = &'a str>) {
    let mut after: Option<usize> = None;
    for name in names {
        match columns.iter().position(|c| c == name) {
            Some(i) => after = Some(i),
            None => {
                let at = after.map_or(columns.len(), |i| i + 1);
                columns.insert(at, name.to_string());
                after = Some(at);
            }
        }
    }
}

/// A CSV field, quoted when needed (RFC 4180).
fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n', '\r']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A JSON value as a CSV field: null is empty, arrays and objects are JSON.
fn csv_value(v: &Json) -> String {
    match v {
        Json::Null => String::new(),
        Json::String(s) => csv_field(s),
        Json::Bool(b) => b.to_string(),
        Json::Number(n) => n.to_string(),
        other => csv_field(&other.to_string()),
    }
}

// ---------------------------------------------------------------- progress

/// The progress line of a sweep, on stderr when it is a terminal.
///
/// ```text
/// sweep [########........]  12/54 done  2 running  1 failed  (3 reused)  elapsed 1:02  ETA 3:10
/// ```
struct SweepBar {
    enabled: bool,
    total: usize,
    reused: usize,
    done: usize,
    running: usize,
    failed: usize,
    /// Particle-steps of the cases to run, and of those finished.
    total_weight: f64,
    done_weight: f64,
    start: Instant,
    drawn: bool,
}

impl SweepBar {
    fn new(wanted: bool, total: usize, reused: usize, total_weight: f64) -> Self {
        SweepBar {
            enabled: wanted && std::io::stderr().is_terminal(),
            total,
            reused,
            done: 0,
            running: 0,
            failed: 0,
            total_weight,
            done_weight: 0.0,
            start: Instant::now(),
            drawn: false,
        }
    }

    fn draw(&mut self) {
        if !self.enabled {
            return;
        }
        const WIDTH: usize = 20;
        let finished = self.reused + self.done + self.failed;
        let frac = if self.total > 0 {
            finished as f64 / self.total as f64
        } else {
            1.0
        };
        let filled = ((frac * WIDTH as f64).round() as usize).min(WIDTH);
        let elapsed = self.start.elapsed().as_secs_f64();
        // Aggregate throughput of the finished cases; the running ones are
        // counted as half done.
        let eta = if self.done_weight > 0.0 {
            let running_half = 0.5 * self.running as f64 * self.total_weight
                / (self.total - self.reused).max(1) as f64;
            let left = (self.total_weight - self.done_weight - running_half).max(0.0);
            format_duration(left * elapsed / self.done_weight)
        } else {
            "--:--".into()
        };
        let line = format!(
            "\rsweep [{}{}]  {}/{} done  {} running  {} failed  ({} reused)  elapsed {}  ETA {eta}\x1b[K",
            "#".repeat(filled),
            ".".repeat(WIDTH - filled),
            self.reused + self.done,
            self.total,
            self.running,
            self.failed,
            self.reused,
            format_duration(elapsed),
        );
        let mut err = std::io::stderr().lock();
        let _ = err.write_all(line.as_bytes());
        let _ = err.flush();
        self.drawn = true;
    }

    fn clear(&mut self) {
        if self.enabled && self.drawn {
            let mut err = std::io::stderr().lock();
            let _ = err.write_all(b"\r\x1b[K");
            let _ = err.flush();
            self.drawn = false;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summaries_flatten_in_document_order() {
        let text = r#"{"case": "x", "tau_xy": {"mean": 1.5, "std_err": 0.1},
            "contact_duration_s": null, "law": {"name": "linear", "k": 10000.0},
            "box_length": [0.1, 0.2], "steps": 7}"#;
        let f = flatten_json(text).unwrap();
        let names: Vec<&str> = f.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(
            names,
            [
                "case",
                "tau_xy",
                "tau_xy_err",
                "contact_duration_s",
                "law_name",
                "law_k",
                "box_length_0",
                "box_length_1",
                "steps"
            ]
        );
        assert_eq!(f[1].1, Json::from(1.5));
        assert_eq!(f[8].1, Json::from(7u64));
    }

    #[test]
    fn new_columns_keep_their_place() {
        let mut cols = vec!["a".to_string(), "c".to_string()];
        merge_columns(&mut cols, ["a", "b", "c", "d"].into_iter());
        assert_eq!(cols, ["a", "b", "c", "d"]);
    }

    #[test]
    fn csv_fields_are_quoted_when_needed() {
        assert_eq!(csv_field("plain"), "plain");
        assert_eq!(csv_field("a,b"), "\"a,b\"");
        assert_eq!(csv_field("say \"x\""), "\"say \"\"x\"\"\"");
        assert_eq!(csv_value(&Json::Null), "");
        assert_eq!(csv_value(&serde_json::json!([4, 4])), "\"[4,4]\"");
    }

    #[test]
    fn values_give_toml_text_and_labels() {
        let doc: ImDocument<String> =
            ImDocument::parse("a = 3.1623e-3 # c\nb = [4, 4, 4]\nc = \"hertz\"\n".to_string())
                .unwrap();
        let v = |k: &str| doc[k].as_value().unwrap().clone();
        // Values taken out of the document lose their original spelling; the
        // default one is the same number.
        assert_eq!(toml_text(&v("a")), "0.0031623");
        assert_eq!(label(&v("a")), "0.0031623");
        assert_eq!(label(&v("b")), "4x4x4");
        assert_eq!(toml_text(&v("c")), "\"hertz\"");
        assert_eq!(label(&v("c")), "hertz");
    }
}
