//! Result files of `granflow run` (layout: `docs/output-format.md`).
//!
//! * `summary.json`: the core [`Summary`] (DESIGN.md §2.4) with the case name,
//!   the code version and the run status in front.
//! * `run.h5`: root attributes (format version, code version, case name, the
//!   effective case TOML, its source, the summary text), the time series in
//!   group `series` (extended and flushed while the run goes), and particle
//!   snapshots in group `snapshots/0000`, `0001`, ...
//!
//! Both are written under temporary names ending in `.partial` and renamed
//! when complete, so a result file with its final name is always whole.

use crate::error::CliError;
use granflow_core::engine::{Simulation, Summary};
use granflow_core::measure::Sample;
use hdf5::types::VarLenUnicode;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::str::FromStr;

/// Version of the HDF5 layout (root attribute `format_version`).
pub const FORMAT_VERSION: i64 = 1;
/// Version of granflow written into the result files.
pub const GRANFLOW_VERSION: &str = env!("CARGO_PKG_VERSION");
/// Samples per chunk of the resizable series datasets.
const SERIES_CHUNK: usize = 1024;

/// Final and temporary paths of the result files in an output directory.
#[derive(Debug, Clone)]
pub struct Paths {
    /// `DIR/summary.json`.
    pub summary: PathBuf,
    /// `DIR/run.h5`.
    pub hdf5: PathBuf,
    /// `DIR/checkpoint.gfck`: the newest checkpoint of an unfinished run.
    pub checkpoint: PathBuf,
}

impl Paths {
    /// The result paths in `dir`.
    pub fn new(dir: &Path) -> Self {
        Paths {
            summary: dir.join("summary.json"),
            hdf5: dir.join("run.h5"),
            checkpoint: dir.join("checkpoint.gfck"),
        }
    }

    /// The temporary name of a result file (`NAME.partial`).
    pub fn partial(path: &Path) -> PathBuf {
        let mut s = path.as_os_str().to_owned();
        s.push(".partial");
        PathBuf::from(s)
    }
}

fn io_failed(what: &Path, e: impl std::fmt::Display) -> CliError {
    CliError::Failed(format!("cannot write {}: {e}", what.display()))
}

/// `summary.json`: run identification followed by every field of the core
/// [`Summary`].
#[derive(Serialize)]
pub struct SummaryJson<'a> {
    /// The case name (`name` in the case file).
    pub case: &'a str,
    /// `completed` or `failed`.
    pub status: &'static str,
    /// The error that stopped a failed run (null when completed).
    pub error: Option<&'a str>,
    /// True when `run.target_relative_error` ended the run before `run.strain`.
    pub stopped_at_target_error: bool,
    /// granflow version.
    pub granflow_version: &'static str,
    /// Path of the case file.
    pub source: &'a str,
    /// The measurements, inputs and cost.
    #[serde(flatten)]
    pub summary: &'a Summary,
}

impl SummaryJson<'_> {
    /// Pretty JSON text with a final newline.
    pub fn to_text(&self) -> Result<String, CliError> {
        let mut s = serde_json::to_string_pretty(self)
            .map_err(|e| CliError::Failed(format!("cannot serialize the summary: {e}")))?;
        s.push('\n');
        Ok(s)
    }
}

/// Write `text` to `path` through `path.partial` and a rename.
pub fn write_atomic(path: &Path, text: &str) -> Result<(), CliError> {
    let tmp = Paths::partial(path);
    std::fs::write(&tmp, text).map_err(|e| io_failed(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| io_failed(path, e))
}

/// Identification of the run stored as root attributes.
#[derive(Debug, Clone, Copy)]
pub struct RunInfo<'a> {
    /// Case name.
    pub case_name: &'a str,
    /// The effective case TOML (after `--set`).
    pub case_toml: &'a str,
    /// Path of the case file.
    pub source: &'a str,
    /// `1 / (rho D^2 gdot^2)`: Pa to dimensionless stress.
    pub stress_scale: f64,
}

/// The real-valued series of group `series`, in file order (one definition
/// for the file and for Python's `Simulation.series()`).
use granflow_core::measure::SERIES_COLUMNS as REAL_COLUMNS;

/// An integer series: its name and how to take it from a sample.
type IntColumn = (&'static str, fn(&Sample) -> u64);

/// The integer series of group `series`.
const INT_COLUMNS: &[IntColumn] = &[("step", |s| s.step)];

/// Names of every dataset of group `series` (for docs and tests).
#[cfg(test)]
pub fn series_names() -> Vec<&'static str> {
    INT_COLUMNS
        .iter()
        .map(|c| c.0)
        .chain(REAL_COLUMNS.iter().map(|c| c.0))
        .collect()
}

/// The HDF5 file of one run, open for writing under its temporary name.
pub struct Hdf5Writer {
    file: hdf5::File,
    tmp: PathBuf,
    path: PathBuf,
    stress_scale: f64,
    real: Vec<hdf5::Dataset>,
    int: Vec<hdf5::Dataset>,
    written: usize,
    snapshots: hdf5::Group,
    n_snapshots: usize,
}

impl Hdf5Writer {
    /// Create `path.partial` with the root attributes and empty series.
    pub fn create(path: &Path, info: RunInfo<'_>) -> Result<Self, CliError> {
        let tmp = Paths::partial(path);
        let fail = |e: hdf5::Error| io_failed(&tmp, e);
        let file = hdf5::File::create(&tmp).map_err(fail)?;
        file.new_attr::<i64>()
            .shape(())
            .create("format_version")
            .and_then(|a| a.write_scalar(&FORMAT_VERSION))
            .map_err(fail)?;
        for (name, value) in [
            ("granflow_version", GRANFLOW_VERSION),
            ("case_name", info.case_name),
            ("case_toml", info.case_toml),
            ("source", info.source),
        ] {
            string_attr(&file, name, value).map_err(fail)?;
        }
        let series = file.create_group("series").map_err(fail)?;
        let resizable = || hdf5::SimpleExtents::resizable([0usize]);
        let real = REAL_COLUMNS
            .iter()
            .map(|(name, _)| {
                series
                    .new_dataset::<f64>()
                    .chunk(SERIES_CHUNK)
                    .shape(resizable())
                    .create(*name)
            })
            .collect::<hdf5::Result<Vec<_>>>()
            .map_err(fail)?;
        let int = INT_COLUMNS
            .iter()
            .map(|(name, _)| {
                series
                    .new_dataset::<u64>()
                    .chunk(SERIES_CHUNK)
                    .shape(resizable())
                    .create(*name)
            })
            .collect::<hdf5::Result<Vec<_>>>()
            .map_err(fail)?;
        let snapshots = file.create_group("snapshots").map_err(fail)?;
        file.flush().map_err(fail)?;
        Ok(Hdf5Writer {
            file,
            tmp: tmp.clone(),
            path: path.to_path_buf(),
            stress_scale: info.stress_scale,
            real,
            int,
            written: 0,
            snapshots,
            n_snapshots: 0,
        })
    }

    fn fail(&self) -> impl Fn(hdf5::Error) -> CliError {
        let tmp = self.tmp.clone();
        move |e| io_failed(&tmp, e)
    }

    /// Append the samples not yet written (`samples` is the whole series so
    /// far) and flush the file.
    pub fn append(&mut self, samples: &[Sample]) -> Result<(), CliError> {
        let new = &samples[self.written.min(samples.len())..];
        if !new.is_empty() {
            let (a, b) = (self.written, self.written + new.len());
            for (ds, (_, f)) in self.real.iter().zip(REAL_COLUMNS) {
                let v: Vec<f64> = new.iter().map(|s| f(s, self.stress_scale)).collect();
                ds.resize(b).map_err(self.fail())?;
                ds.write_slice(&v, a..b).map_err(self.fail())?;
            }
            for (ds, (_, f)) in self.int.iter().zip(INT_COLUMNS) {
                let v: Vec<u64> = new.iter().map(f).collect();
                ds.resize(b).map_err(self.fail())?;
                ds.write_slice(&v, a..b).map_err(self.fail())?;
            }
            self.written = b;
        }
        self.file.flush().map_err(self.fail())
    }

    /// Write the current particle state as the next snapshot group.
    pub fn snapshot(&mut self, sim: &Simulation) -> Result<(), CliError> {
        self.write_snapshot(&Snapshot::of(sim))
    }

    /// Number of snapshot groups written.
    pub fn snapshots(&self) -> usize {
        self.n_snapshots
    }

    /// Write `snap` as the next snapshot group (`snapshots/NNNN`) and flush.
    pub fn write_snapshot(&mut self, snap: &Snapshot) -> Result<(), CliError> {
        let fail = self.fail();
        let g = self
            .snapshots
            .create_group(&format!("{:04}", self.n_snapshots))
            .map_err(&fail)?;
        g.new_attr::<u64>()
            .shape(())
            .create("step")
            .and_then(|a| a.write_scalar(&snap.step))
            .map_err(&fail)?;
        for (name, value) in [
            ("time", snap.time),
            ("strain", snap.strain),
            ("offset", snap.offset),
        ] {
            g.new_attr::<f64>()
                .shape(())
                .create(name)
                .and_then(|a| a.write_scalar(&value))
                .map_err(&fail)?;
        }
        let n = snap.radius.len();
        for (name, data) in [("position", &snap.position), ("velocity", &snap.velocity)] {
            g.new_dataset::<f64>()
                .shape([n, 3])
                .create(name)
                .and_then(|d| d.write_raw(data))
                .map_err(&fail)?;
        }
        g.new_dataset::<f64>()
            .shape([n])
            .create("radius")
            .and_then(|d| d.write_raw(&snap.radius))
            .map_err(&fail)?;
        self.file.flush().map_err(&fail)?;
        self.n_snapshots += 1;
        Ok(())
    }

    /// Store the summary text as attribute `summary_json`, close the file and
    /// give it its final name.
    pub fn finish(self, summary_json: &str) -> Result<(), CliError> {
        string_attr(&self.file, "summary_json", summary_json).map_err(self.fail())?;
        self.file.flush().map_err(self.fail())?;
        let Hdf5Writer {
            file,
            tmp,
            path,
            real,
            int,
            snapshots,
            ..
        } = self;
        // Close every handle before the rename.
        drop((real, int, snapshots));
        file.close().map_err(|e| io_failed(&tmp, e))?;
        std::fs::rename(&tmp, &path).map_err(|e| io_failed(&path, e))
    }
}

/// One particle snapshot: the state at a step, positions and velocities
/// flattened row-major (`[x0, y0, z0, x1, ...]`).
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Step.
    pub step: u64,
    /// Time (s).
    pub time: f64,
    /// Strain.
    pub strain: f64,
    /// Lees–Edwards offset (m).
    pub offset: f64,
    /// Positions (m), 3 per particle.
    pub position: Vec<f64>,
    /// Velocities (m/s), 3 per particle.
    pub velocity: Vec<f64>,
    /// Radii (m).
    pub radius: Vec<f64>,
}

impl Snapshot {
    /// The current state of `sim`.
    pub fn of(sim: &Simulation) -> Self {
        Snapshot {
            step: sim.steps(),
            time: sim.time(),
            strain: sim.strain(),
            offset: sim.domain().offset(),
            position: sim.positions().iter().flatten().copied().collect(),
            velocity: sim.velocities().iter().flatten().copied().collect(),
            radius: sim.radii().to_vec(),
        }
    }
}

/// The snapshots of the run file `path` taken at or before step `max_step`,
/// in file order (for a resumed run, which rewrites the file).
pub fn read_snapshots(path: &Path, max_step: u64) -> hdf5::Result<Vec<Snapshot>> {
    let file = hdf5::File::open(path)?;
    let group = file.group("snapshots")?;
    let mut names = group.member_names()?;
    names.sort();
    let mut out = Vec::new();
    for name in names {
        let g = group.group(&name)?;
        let step: u64 = g.attr("step")?.read_scalar()?;
        if step > max_step {
            continue;
        }
        let real = |n: &str| -> hdf5::Result<f64> { g.attr(n)?.read_scalar() };
        out.push(Snapshot {
            step,
            time: real("time")?,
            strain: real("strain")?,
            offset: real("offset")?,
            position: g.dataset("position")?.read_raw()?,
            velocity: g.dataset("velocity")?.read_raw()?,
            radius: g.dataset("radius")?.read_raw()?,
        });
    }
    Ok(out)
}

/// The root attribute `case_toml` of the run file `path`.
pub fn read_case_toml(path: &Path) -> hdf5::Result<String> {
    let file = hdf5::File::open(path)?;
    let v: VarLenUnicode = file.attr("case_toml")?.read_scalar()?;
    Ok(v.as_str().to_string())
}

/// Write checkpoint `bytes` to `path` so that `path` always holds a whole
/// checkpoint: through `path.partial`, synced to disk, then renamed (and
/// the directory synced, so the rename survives a crash).
pub fn write_checkpoint(path: &Path, bytes: &[u8]) -> Result<(), CliError> {
    use std::io::Write;
    let tmp = Paths::partial(path);
    let mut f = std::fs::File::create(&tmp).map_err(|e| io_failed(&tmp, e))?;
    f.write_all(bytes).map_err(|e| io_failed(&tmp, e))?;
    f.sync_all().map_err(|e| io_failed(&tmp, e))?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(|e| io_failed(path, e))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        if let Ok(d) = std::fs::File::open(dir) {
            // Not supported on every file system; the rename itself is atomic.
            let _ = d.sync_all();
        }
    }
    Ok(())
}

/// A scalar variable-length UTF-8 string attribute.
fn string_attr(loc: &hdf5::Location, name: &str, value: &str) -> hdf5::Result<()> {
    // Interior NUL bytes cannot be stored in a C string; they never occur in
    // TOML or JSON text, but do not fail on them.
    let clean = value.replace('\0', "");
    let v = VarLenUnicode::from_str(&clean).map_err(|e| hdf5::Error::from(e.to_string()))?;
    loc.new_attr::<VarLenUnicode>()
        .shape(())
        .create(name)?
        .write_scalar(&v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_names_are_the_documented_ones() {
        assert_eq!(
            series_names(),
            [
                "step",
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
            ]
        );
    }

    #[test]
    fn partial_names_append_a_suffix() {
        assert_eq!(
            Paths::partial(Path::new("out/run.h5")),
            PathBuf::from("out/run.h5.partial")
        );
    }
}
