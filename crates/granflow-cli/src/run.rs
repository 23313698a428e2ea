//! `granflow run CASE.toml [--out DIR] [--set KEY=VALUE ...] [--threads N] [--quiet]`:
//! one sheared-box simulation (DESIGN.md §2.1).
//!
//! Everything the user gave is checked before anything is written: the case
//! (schema, ranges, `--set`), the engine spec (time-step stability, box), the
//! thread count and the output directory (created and probed for writing).
//! Bad input prints `error: <message>` and exits with status 2, leaving no
//! result files. The run then writes `run.h5.partial` as it goes (series
//! flushed every [`FLUSH_INTERVAL`], snapshots evenly spaced in strain) and
//! renames the results to `run.h5` and `summary.json` at the end. A numerical
//! blow-up keeps what was measured: both files are written with
//! `"status": "failed"` and the error, and the exit status is 1.
//!
//! The full state is saved to `checkpoint.gfck` every `--checkpoint-every`
//! seconds of wall time and on SIGINT/SIGTERM; `--resume` continues from it
//! (after a hard kill too) to a result identical to the bit to an
//! uninterrupted run.

use crate::error::CliError;
use crate::output::{
    read_case_toml, read_snapshots, write_checkpoint, Hdf5Writer, Paths, RunInfo, Snapshot,
    SummaryJson, GRANFLOW_VERSION,
};
use crate::progress::{format_duration, ProgressBar};
use clap::Args;
use granflow_config::{core_invalid, key_position, load_case_file, Case, CaseError};
use granflow_core::engine::{RunParameters, Simulation, SimulationSpec};
use granflow_core::measure::Estimate;
use granflow_core::Error as CoreError;
use std::ops::ControlFlow;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Longest wall time between two flushes of the HDF5 series.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(2);
/// Default wall time between two checkpoints (`--checkpoint-every`), s.
pub const DEFAULT_CHECKPOINT_SECONDS: f64 = 300.0;
/// Default number of particle snapshots (`output.snapshots`).
pub const DEFAULT_SNAPSHOTS: u32 = 5;
/// Strain between checks of `run.target_relative_error`.
pub const STOP_CHECK_STRAIN: f64 = 1.0;
/// `granflow run`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// The case file (TOML; see configs/ji-shen-2006/).
    case: PathBuf,
    /// Output directory [default: runs/<case name>].
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Override a case value by its dotted key, e.g. --set flow.solid_fraction=0.5 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Worker threads [default: all cores]; systems under 20,000 grains step on one thread (faster there); results are bit-identical for any count.
    #[arg(long, value_name = "N")]
    threads: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Continue from the checkpoint in the output directory (DIR/checkpoint.gfck);
    /// the result is bit-identical to an uninterrupted run. Without one, start afresh.
    #[arg(long)]
    resume: bool,
    /// Wall time in seconds between checkpoints (0: only on SIGINT/SIGTERM).
    #[arg(long, value_name = "SECONDS", default_value_t = DEFAULT_CHECKPOINT_SECONDS)]
    checkpoint_every: f64,
}

/// A core error raised while building the simulation, as a case-file message
/// naming the key (bad input) or as a failure.
fn from_core(case: &Case, e: CoreError) -> CliError {
    match e {
        CoreError::InvalidParameter { .. }
        | CoreError::MissingParameter { .. }
        | CoreError::ConflictingParameters { .. } => {
            let (key, message) = core_invalid(e);
            let key = match key.as_str() {
                "box_size" => "box.size_in_diameters".to_string(),
                _ => key,
            };
            CliError::Usage(
                CaseError {
                    source: case.source.clone(),
                    position: key_position(&case.text, &key),
                    key: Some(key),
                    message,
                }
                .to_string(),
            )
        }
        other => CliError::Failed(other.to_string()),
    }
}

/// A file-name-safe version of a name (the default output directories
/// `runs/<case name>` and `sweeps/<sweep name>`).
pub fn dir_name(name: &str) -> String {
    let s: String = name
        .trim()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect();
    if s.chars().all(|c| c == '.') {
        "case".to_string()
    } else {
        s
    }
}

/// Create `dir` if needed and check that files can be created in it.
pub fn prepare_dir(dir: &Path) -> Result<(), CliError> {
    let shown = dir.display();
    std::fs::create_dir_all(dir)
        .map_err(|e| CliError::Usage(format!("cannot create the output directory {shown}: {e}")))?;
    let probe = dir.join(format!(".granflow-write-check-{}", std::process::id()));
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
        .map_err(|e| {
            CliError::Usage(format!("the output directory {shown} is not writable: {e}"))
        })?;
    std::fs::remove_file(&probe).map_err(|e| {
        CliError::Usage(format!(
            "cannot remove the probe file {}: {e}",
            probe.display()
        ))
    })
}

/// A case loaded and checked down to the engine spec: what a run needs.
#[derive(Debug, Clone)]
pub struct PreparedCase {
    /// The validated case (its effective TOML in `case.text`).
    pub case: Case,
    /// The engine input.
    pub spec: SimulationSpec,
    /// Derived run parameters (particle count, dt, shear rate).
    pub parameters: RunParameters,
}

impl PreparedCase {
    /// Load `path` with `overrides` (`KEY=VALUE`) and check it down to the
    /// engine spec (schema, ranges, time-step stability, box).
    pub fn load(path: &Path, overrides: &[String]) -> Result<Self, CaseError> {
        let case = load_case_file(path, overrides)?;
        let (spec, parameters) = case.to_spec()?;
        Ok(PreparedCase {
            case,
            spec,
            parameters,
        })
    }

    /// Time steps to the target strain (as `run_to_strain` counts them).
    pub fn steps(&self) -> u64 {
        self.parameters
            .steps_to_strain(self.spec.strain)
            .unwrap_or(0)
    }

    /// Estimated cost: particles times time steps.
    pub fn particle_steps(&self) -> f64 {
        self.parameters.n_particles as f64 * self.steps() as f64
    }
}

/// How [`run_case`] reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Report {
    /// Draw the progress bar (on a terminal only).
    pub progress: bool,
    /// Print the summary lines on stdout at the end.
    pub summary: bool,
}

/// The thread count of `--threads` (default: all cores).
pub fn thread_count(requested: Option<usize>, option: &str) -> Result<usize, CliError> {
    match requested {
        Some(0) => Err(CliError::Usage(format!(
            "invalid value 0 for {option}: expected at least 1"
        ))),
        Some(n) => Ok(n),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// Run `granflow run`.
pub fn run(args: &RunArgs) -> Result<(), CliError> {
    let prepared =
        PreparedCase::load(&args.case, &args.set).map_err(|e| CliError::Usage(e.to_string()))?;
    let threads = thread_count(args.threads, "--threads")?;
    let checkpointing = Checkpointing::from_seconds(args.checkpoint_every, args.resume)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new("runs").join(dir_name(&prepared.case.file.name)));
    prepare_dir(&out)?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| CliError::Failed(format!("cannot start {threads} threads: {e}")))?;
    let report = Report {
        progress: !args.quiet,
        summary: true,
    };
    pool.install(|| run_case(&prepared.case, prepared.spec, &out, report, checkpointing))
}

/// Strains of the snapshots: `n` evenly spaced in [0, target], both ends
/// included (one snapshot: the final state).
fn snapshot_strains(n: u32, target: f64) -> Vec<f64> {
    match n {
        0 => Vec::new(),
        1 => vec![target],
        n => (0..n).map(|k| target * k as f64 / (n - 1) as f64).collect(),
    }
}

/// How [`run_case`] saves and resumes its state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Checkpointing {
    /// Wall time between two periodic checkpoints (None: only on SIGINT or
    /// SIGTERM).
    pub every: Option<Duration>,
    /// Continue from the checkpoint in the output directory, if there is one.
    pub resume: bool,
}

impl Checkpointing {
    /// The `--checkpoint-every SECONDS` value: > 0, or 0 for no periodic
    /// checkpoints.
    pub fn from_seconds(seconds: f64, resume: bool) -> Result<Self, CliError> {
        if !(seconds.is_finite() && seconds >= 0.0) {
            return Err(CliError::Usage(format!(
                "invalid value {seconds} for --checkpoint-every: expected a wall time in seconds >= 0 (0: only on SIGINT/SIGTERM)"
            )));
        }
        Ok(Checkpointing {
            every: (seconds > 0.0).then(|| Duration::from_secs_f64(seconds)),
            resume,
        })
    }
}

/// What a run directory holds when `--resume` looks at it.
enum Start {
    /// A simulation restored from the checkpoint, with the snapshots that
    /// the old run file holds up to its step.
    Resumed(Simulation, Vec<Snapshot>),
    /// Nothing to continue: a new simulation.
    Fresh(Simulation),
}

/// Restore the run in `paths` (`--resume`), or build a new one; `Ok(None)`
/// when `paths` already holds a completed run of this case.
fn start(
    case: &Case,
    spec: SimulationSpec,
    paths: &Paths,
    checkpointing: Checkpointing,
    report: Report,
) -> Result<Option<Start>, CliError> {
    let ckpt = &paths.checkpoint;
    if !checkpointing.resume {
        remove_if_present(ckpt)?;
        return Simulation::new(spec)
            .map(|s| Some(Start::Fresh(s)))
            .map_err(|e| from_core(case, e));
    }
    match std::fs::read(ckpt) {
        Ok(bytes) => {
            let sim = Simulation::resume(spec, &bytes).map_err(|e| match e {
                CoreError::BadCheckpoint(m) => {
                    CliError::Usage(format!("cannot resume from {}: {m}", ckpt.display()))
                }
                e => from_core(case, e),
            })?;
            // Snapshots up to the checkpoint, from the unfinished file (or
            // the closed one of an interrupted run).
            let partial = Paths::partial(&paths.hdf5);
            let old = if partial.exists() {
                partial
            } else {
                paths.hdf5.clone()
            };
            let snaps = match read_snapshots(&old, sim.steps()) {
                Ok(s) => s,
                Err(e) => {
                    eprintln!(
                        "warning: cannot read the snapshots of {} ({e}); the resumed run.h5 lacks the snapshots before step {}",
                        old.display(),
                        sim.steps()
                    );
                    Vec::new()
                }
            };
            if report.summary {
                eprintln!(
                    "resuming from {} at step {} (strain {:.4})",
                    ckpt.display(),
                    sim.steps(),
                    sim.strain()
                );
            }
            Ok(Some(Start::Resumed(sim, snaps)))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if completed_run_of(case, paths)? {
                if report.summary {
                    eprintln!(
                        "nothing to resume: {} holds a completed run of this case",
                        paths.summary.display()
                    );
                }
                return Ok(None);
            }
            if report.summary {
                eprintln!(
                    "no checkpoint {} yet: starting from the beginning",
                    ckpt.display()
                );
            }
            Simulation::new(spec)
                .map(|s| Some(Start::Fresh(s)))
                .map_err(|e| from_core(case, e))
        }
        Err(e) => Err(CliError::Usage(format!(
            "cannot read {}: {e}",
            ckpt.display()
        ))),
    }
}

/// True when `paths` holds a completed run of `case` (`summary.json` says
/// `completed`, `run.h5` stores the same effective case); an error when it
/// holds a completed run of another case.
fn completed_run_of(case: &Case, paths: &Paths) -> Result<bool, CliError> {
    let Ok(text) = std::fs::read_to_string(&paths.summary) else {
        return Ok(false);
    };
    let completed = serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v.get("status").and_then(|s| s.as_str()).map(String::from))
        .is_some_and(|s| s == "completed");
    if !completed {
        return Ok(false);
    }
    match read_case_toml(&paths.hdf5) {
        Ok(stored) if stored == case.text => Ok(true),
        _ => Err(CliError::Usage(format!(
            "{} holds a completed run of another case; choose another --out, or run without --resume to replace it",
            paths.summary.display()
        ))),
    }
}

/// Remove `path` if it exists.
pub(crate) fn remove_if_present(path: &Path) -> Result<(), CliError> {
    match std::fs::remove_file(path) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(CliError::Failed(format!(
            "cannot remove {}: {e}",
            path.display()
        ))),
    }
}

/// Build (or, with `checkpointing.resume`, restore), run and write one case
/// into the existing directory `out`, on the current rayon pool (install one
/// to choose the thread count): writes `summary.json` and `run.h5` through
/// `.partial` files, and `checkpoint.gfck` every `checkpointing.every` of
/// wall time and on SIGINT/SIGTERM (removed when the run completes). A
/// numerical failure still writes both result files (status `failed`) and
/// returns [`CliError::Failed`].
///
/// The run is a fixed sequence of steps whatever the wall clock does:
/// snapshots at the steps of their strains, `run.target_relative_error`
/// checked at the steps of whole strains, checkpoints taken between steps
/// after those events. A resumed run therefore repeats the uninterrupted
/// one to the bit (only the summary's cost fields differ).
pub fn run_case(
    case: &Case,
    spec: SimulationSpec,
    out: &Path,
    report: Report,
    checkpointing: Checkpointing,
) -> Result<(), CliError> {
    let target = spec.strain;
    let paths = Paths::new(out);
    let (mut sim, recovered) = match start(case, spec, &paths, checkpointing, report)? {
        None => return Ok(()),
        Some(Start::Fresh(sim)) => (sim, None),
        Some(Start::Resumed(sim, snaps)) => (sim, Some(snaps)),
    };
    let run = *sim.parameters();
    let mut h5 = Hdf5Writer::create(
        &paths.hdf5,
        RunInfo {
            case_name: &case.file.name,
            case_toml: &case.text,
            source: &case.source,
            stress_scale: sim.stress_scale(),
        },
    )?;
    // Fails (naming the shear rate) without shear; every smaller strain
    // then has a step count too.
    let target_steps = sim
        .steps_to_strain(target)
        .map_err(|e| from_core(case, e))?;
    let steps_for = |s: f64| run.steps_to_strain(s).unwrap_or(target_steps);
    let snapshot_steps: Vec<u64> = snapshot_strains(
        case.file.output.snapshots.unwrap_or(DEFAULT_SNAPSHOTS),
        target,
    )
    .into_iter()
    .map(steps_for)
    .collect();
    let target_error = case.file.run.target_relative_error;
    // Checks of the target error at whole strains 1, 2, ... (their steps).
    let check_at = |k: u64| steps_for(k as f64 * STOP_CHECK_STRAIN);
    let mut next_check = 1u64;
    let mut next_snapshot = 0usize;
    if let Some(snaps) = recovered {
        // Events at or before the checkpoint's step happened before it.
        for s in &snaps {
            h5.write_snapshot(s)?;
        }
        next_snapshot = snapshot_steps.partition_point(|&s| s <= sim.steps());
        if snaps.len() < next_snapshot {
            // Keep the numbering of the snapshots that follow.
            eprintln!(
                "warning: {} of {next_snapshot} snapshots before step {} recovered",
                snaps.len(),
                sim.steps()
            );
        }
        while check_at(next_check) <= sim.steps() {
            next_check += 1;
        }
    }
    h5.append(sim.samples())?;
    let mut bar = ProgressBar::new(report.progress, target, sim.n_particles());
    bar.update(sim.steps(), sim.strain());
    let mut last_checkpoint = Instant::now();
    let mut failure = None;
    let mut stopped_early = false;
    let mut interrupted = false;
    loop {
        // Events of the current step.
        while next_snapshot < snapshot_steps.len() && snapshot_steps[next_snapshot] <= sim.steps() {
            h5.snapshot(&sim)?;
            next_snapshot += 1;
        }
        if let Some(t) = target_error {
            if check_at(next_check) <= sim.steps() {
                next_check += 1;
                if sim.steady_stress().reached(t) {
                    stopped_early = true;
                    if next_snapshot < snapshot_steps.len() {
                        h5.snapshot(&sim)?;
                    }
                    break;
                }
            }
        }
        if sim.steps() >= target_steps {
            break;
        }
        if crate::signals::interrupted() {
            interrupted = true;
            write_checkpoint(&paths.checkpoint, &sim.checkpoint())?;
            break;
        }
        if checkpointing
            .every
            .is_some_and(|every| last_checkpoint.elapsed() >= every)
        {
            write_checkpoint(&paths.checkpoint, &sim.checkpoint())?;
            last_checkpoint = Instant::now();
        }
        // Run to the next event, returning to flush the series every
        // FLUSH_INTERVAL, when a checkpoint is due, and at once after a signal.
        let mut next_event = target_steps;
        if let Some(&s) = snapshot_steps.get(next_snapshot) {
            next_event = next_event.min(s);
        }
        if target_error.is_some() {
            next_event = next_event.min(check_at(next_check));
        }
        let flush_started = Instant::now();
        let r = sim.run_to_step(next_event, target, |p| {
            bar.update(p.step, p.strain);
            let checkpoint_due = checkpointing
                .every
                .is_some_and(|every| last_checkpoint.elapsed() >= every);
            if flush_started.elapsed() >= FLUSH_INTERVAL
                || checkpoint_due
                || crate::signals::interrupted()
            {
                ControlFlow::Break(())
            } else {
                ControlFlow::Continue(())
            }
        });
        h5.append(sim.samples())?;
        if let Err(e) = r {
            failure = Some(e);
            break;
        }
    }
    h5.append(sim.samples())?;
    bar.finish();
    let summary = sim.summary();
    let message = match (&failure, interrupted) {
        (Some(e), _) => Some(e.to_string()),
        (None, true) => Some(format!(
            "interrupted by a signal at step {} (strain {:.4})",
            sim.steps(),
            sim.strain()
        )),
        (None, false) => None,
    };
    let text = SummaryJson {
        case: &case.file.name,
        status: if failure.is_some() {
            "failed"
        } else if interrupted {
            "interrupted"
        } else {
            "completed"
        },
        error: message.as_deref(),
        stopped_at_target_error: stopped_early,
        granflow_version: GRANFLOW_VERSION,
        source: &case.source,
        summary: &summary,
    }
    .to_text()?;
    h5.finish(&text)?;
    crate::output::write_atomic(&paths.summary, &text)?;
    if let (Some(m), true) = (&message, interrupted && failure.is_none()) {
        return Err(CliError::Interrupted(format!(
            "{m}; measurements so far written to {} and {}, state saved to {} (continue with --resume)",
            paths.summary.display(),
            paths.hdf5.display(),
            paths.checkpoint.display()
        )));
    }
    if let Some(m) = message {
        return Err(CliError::Failed(format!(
            "{m} (measurements so far written to {} and {})",
            paths.summary.display(),
            paths.hdf5.display()
        )));
    }
    remove_if_present(&paths.checkpoint)?;
    if report.summary {
        print_summary(case, &summary, &paths);
    }
    Ok(())
}

fn pm(e: &Estimate) -> String {
    format!("{:.5} ± {:.5}", e.mean, e.std_err)
}

fn print_summary(case: &Case, s: &granflow_core::engine::Summary, paths: &Paths) {
    println!("case          {} ({})", case.file.name, case.source);
    println!(
        "particles     {}   law {}   phi {}   S {}",
        s.n_particles, s.law.name, s.solid_fraction, s.shear_rate
    );
    println!(
        "steps         {}   strain {:.4}   dt {:.4e} s",
        s.steps, s.strain, s.dt
    );
    println!(
        "wall time     {:.2} s ({})   {:.3e} particle-steps/s on {} thread{}",
        s.wall_seconds,
        format_duration(s.wall_seconds),
        s.particle_steps_per_second,
        s.threads,
        if s.threads == 1 { "" } else { "s" }
    );
    println!(
        "steady from   strain {:.3} ({} of {} samples)",
        s.steady_start_strain, s.steady_samples, s.samples
    );
    println!("tau*_xy       {}", pm(&s.tau_xy));
    println!("tau*_yy       {}", pm(&s.tau_yy));
    println!("coordination  {}", pm(&s.coordination));
    println!("summary       {}", paths.summary.display());
    println!("hdf5          {}", paths.hdf5.display());
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_include_both_ends() {
        assert_eq!(snapshot_strains(0, 2.0), Vec::<f64>::new());
        assert_eq!(snapshot_strains(1, 2.0), vec![2.0]);
        assert_eq!(snapshot_strains(3, 2.0), vec![0.0, 1.0, 2.0]);
    }

    #[test]
    fn directory_names_are_safe() {
        assert_eq!(dir_name("ji-shen-2006-linear"), "ji-shen-2006-linear");
        assert_eq!(dir_name("a/b c"), "a_b_c");
        assert_eq!(dir_name(".."), "case");
    }
}
