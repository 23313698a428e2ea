//! The case-file schema (DESIGN.md §2.2): one table per concern, SI units,
//! unknown keys rejected.
//!
//! ```toml
//! name = "ji-shen-2006-linear"
//! [particles]
//! diameter = { distribution = "uniform", min = 0.009, max = 0.011 }
//! density = 1000.0
//! [contact]
//! law = "linear"          # or "hertz", "power"
//! k = 1.0e4
//! c = 0.52                # or: restitution = 0.6 (calibrated for the mean pair)
//! [box]
//! size_in_diameters = [10, 10, 10]
//! [flow]
//! kind = "simple_shear"
//! solid_fraction = 0.6
//! shear_rate = 0.01       # dimensionless S
//! [run]
//! strain = 50.0
//! dt = { contact_time_fraction = 50 }
//! seed = 1
//! ```

use serde::{Deserialize, Serialize};

/// A whole case file.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct CaseFile {
    /// Name of the case (used in output files).
    pub name: String,
    /// Grain sizes and density.
    pub particles: Particles,
    /// The normal contact law.
    pub contact: Contact,
    /// The periodic box.
    #[serde(rename = "box")]
    pub box_: BoxTable,
    /// The imposed flow.
    pub flow: Flow,
    /// Run length, time step, seed, sampling.
    pub run: Run,
    /// What to write besides summary.json.
    #[serde(default)]
    pub output: Output,
}

/// `[particles]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Particles {
    /// Diameter (m): a number (monodisperse) or a distribution table.
    pub diameter: Diameter,
    /// Density (kg/m^3).
    pub density: f64,
}

/// `particles.diameter`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Diameter {
    /// All grains of this diameter (m).
    Fixed(f64),
    /// A size distribution.
    Distribution(DiameterDistribution),
}

/// `particles.diameter = { distribution = "...", ... }`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DiameterDistribution {
    /// Only `"uniform"` for now: diameters uniform in [min, max].
    pub distribution: String,
    /// Smallest diameter (m).
    pub min: f64,
    /// Largest diameter (m).
    pub max: f64,
}

/// `[contact]`: the same options as the CLI's law flags.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Contact {
    /// `linear`, `hertz` or `power`.
    pub law: String,
    /// Stiffness K (N/m^alpha).
    pub k: Option<f64>,
    /// Damping C (N s/m^(1+beta)).
    pub c: Option<f64>,
    /// Target restitution of the mean pair (C calibrated at the impact velocity).
    pub restitution: Option<f64>,
    /// Dissipative time A (s) of the beta = 1/2 law.
    pub a: Option<f64>,
    /// Stiffness exponent (power law).
    pub alpha: Option<f64>,
    /// Damping exponent (hertz, power).
    pub beta: Option<f64>,
    /// Young's modulus (Pa) for the Hertz stiffness of Eq. 4.
    pub young: Option<f64>,
    /// Poisson ratio with `young`.
    pub poisson: Option<f64>,
    /// `allowed` (default, the paper) or `clamped`.
    pub tension: Option<String>,
    /// Impact velocity (m/s) at which `restitution` is calibrated when it
    /// depends on velocity; default 0.6 m/s (the paper's Table 1).
    pub calibration_velocity: Option<f64>,
}

/// `[box]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct BoxTable {
    /// Edge lengths in mean diameters, [x (flow), y (gradient), z (neutral)].
    pub size_in_diameters: [f64; 3],
}

/// `[flow]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Flow {
    /// Only `"simple_shear"` (Lees–Edwards) for now.
    pub kind: String,
    /// Solid fraction phi in (0, 0.74).
    pub solid_fraction: f64,
    /// Dimensionless shear rate S = gdot sqrt(rho D^3 / K_ref).
    pub shear_rate: f64,
    /// K_ref in S (N/m); default 1e4 (the paper's linear stiffness, used for all laws).
    pub reference_stiffness: Option<f64>,
}

/// `[run]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Run {
    /// Shear strain gdot t to run to (the paper: 50).
    pub strain: f64,
    /// Time step.
    pub dt: Dt,
    /// Random seed of the initial state.
    pub seed: u64,
    /// Strain between samples of the measured time series (default 0.01).
    pub sample_strain: Option<f64>,
    /// Stop before `strain` once the relative standard errors of tau_xy and
    /// tau_yy over the steady window are both at most this (e.g. 0.01);
    /// `strain` is then the maximum. Checked every `STOP_CHECK_STRAIN`.
    pub target_relative_error: Option<f64>,
    /// Stop with an error when an overlap exceeds this fraction of the
    /// smaller radius, in (0, 1] (default 0.5).
    pub max_overlap_over_radius: Option<f64>,
    /// Verlet skin: `"auto"` (default: tuned during the run from 0.2 D) or
    /// a fixed fraction of D in (0, 1].
    pub skin: Option<Skin>,
    /// Inner neighbour list: its skin as a fraction of D in (0, 1]
    /// (default 0.05), or `"off"`. Changes the cost only, never a result.
    pub inner_skin: Option<Skin>,
}

/// `run.skin`: `"auto"` or a fraction of D.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Skin {
    /// A fixed skin, in mean diameters.
    Fixed(f64),
    /// Must be `"auto"`.
    Named(String),
}

/// `run.dt`: seconds, or a fraction of a binary contact time.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(untagged)]
pub enum Dt {
    /// The time step in seconds.
    Seconds(f64),
    /// `{ contact_time_fraction = N, of = "linear_equivalent" | "law" }`.
    Fraction(DtFraction),
}

/// `run.dt = { contact_time_fraction = N }`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct DtFraction {
    /// dt = t_c / N.
    pub contact_time_fraction: f64,
    /// Whose contact time: `linear_equivalent` (default: the linear law with
    /// K_ref and the mean pair, the paper's choice for all laws) or `law`
    /// (the case's own law at the impact velocity gdot D).
    pub of: Option<String>,
}

/// `[output]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// Number of particle snapshots written to the HDF5 file (default 5).
    pub snapshots: Option<u32>,
    /// Track contact durations (default true).
    pub contact_durations: Option<bool>,
}
