//! `granflow collide` and `granflow calibrate`: the two-body collision lab.

use crate::error::{from_core, CliError};
use clap::{Args, ValueEnum};
use granflow_core::calibrate::{calibrate, CalibrationMethod};
use granflow_core::collision::{Collision, CollisionResult, Method, Outcome};
use granflow_core::contact::{LawDescription, LawInput, NormalLaw, Tension};
use serde::Serialize;
use std::io::Write;
use std::path::PathBuf;

/// Contact-law options shared by `collide` and `calibrate` (DESIGN.md §2.1).
#[derive(Args, Debug, Clone)]
pub struct LawArgs {
    /// Contact law: linear, hertz or power.
    #[arg(long, default_value = "linear")]
    pub law: String,
    /// Stiffness K (N/m^alpha).
    #[arg(long)]
    pub k: Option<f64>,
    /// Stiffness exponent alpha (power law; 1 for linear, 1.5 for hertz).
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Damping exponent beta (required for hertz and power).
    #[arg(long)]
    pub beta: Option<f64>,
    /// Effective mass m_i m_j / (m_i + m_j) (kg).
    #[arg(long = "mass-eff")]
    pub mass_eff: Option<f64>,
    /// Diameter of two equal spheres (m), with --density.
    #[arg(long)]
    pub diameter: Option<f64>,
    /// Density of two equal spheres (kg/m^3), with --diameter.
    #[arg(long)]
    pub density: Option<f64>,
    /// Young's modulus (Pa): Hertz stiffness from Eq. 4 instead of --k.
    #[arg(long)]
    pub young: Option<f64>,
    /// Poisson ratio, with --young.
    #[arg(long)]
    pub poisson: Option<f64>,
    /// Force reversal allowed (paper) or force clamped at zero.
    #[arg(long, value_enum, default_value_t = TensionArg::Allowed)]
    pub tension: TensionArg,
}

/// `--tension` values.
#[derive(ValueEnum, Clone, Copy, Debug)]
pub enum TensionArg {
    /// The force may become attractive; contact ends at zero overlap.
    Allowed,
    /// The force is clamped at zero; contact ends at zero force.
    Clamped,
}

impl From<TensionArg> for Tension {
    fn from(t: TensionArg) -> Self {
        match t {
            TensionArg::Allowed => Tension::Allowed,
            TensionArg::Clamped => Tension::Clamped,
        }
    }
}

impl LawArgs {
    fn input(&self) -> LawInput {
        LawInput {
            law: Some(self.law.clone()),
            k: self.k,
            alpha: self.alpha,
            beta: self.beta,
            mass_eff: self.mass_eff,
            diameter: self.diameter,
            density: self.density,
            young: self.young,
            poisson: self.poisson,
            tension: self.tension.into(),
            ..LawInput::default()
        }
    }
}

/// `granflow collide`.
#[derive(Args, Debug)]
pub struct CollideArgs {
    #[command(flatten)]
    law: LawArgs,
    /// Damping C (N s/m^(1+beta)).
    #[arg(long)]
    c: Option<f64>,
    /// Dissipative time A (s) of the beta = 1/2 law: C = (3/2) A K (Eq. 7).
    #[arg(long)]
    a: Option<f64>,
    /// Target restitution: C is calibrated at --v0 first.
    #[arg(long)]
    restitution: Option<f64>,
    /// Impact velocity (m/s).
    #[arg(long)]
    v0: f64,
    /// Integration method.
    #[arg(long, value_enum, default_value_t = MethodArg::Adaptive)]
    method: MethodArg,
    /// Relative tolerance of the adaptive method.
    #[arg(long, default_value_t = granflow_core::collision::DEFAULT_RTOL)]
    rtol: f64,
    /// Time step (s) of the fixed-step method.
    #[arg(long)]
    dt: Option<f64>,
    /// Fixed-step method with dt = t_c / N (t_c of this collision).
    #[arg(long = "steps-per-contact")]
    steps_per_contact: Option<f64>,
    /// Write the time series (t, overlap, force, velocity) as CSV to this file.
    #[arg(long)]
    series: Option<PathBuf>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

/// `--method` values.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq)]
pub enum MethodArg {
    /// Error-controlled Dormand–Prince 5(4) with exact event location.
    Adaptive,
    /// The bulk engine's velocity-Verlet step at a fixed dt.
    Fixed,
}

/// JSON of `collide --json` (DESIGN.md §2.1).
#[derive(Serialize)]
struct CollideJson {
    restitution: f64,
    contact_time: Option<f64>,
    max_overlap: f64,
    max_force: f64,
    min_force: f64,
    dissipated_energy: f64,
    outcome: &'static str,
    steps: u64,
    force_evaluations: u64,
    v0: f64,
    m_eff: f64,
    method: &'static str,
    dt: Option<f64>,
    law: LawDescription,
    calibrated_c: Option<f64>,
}

/// Run `granflow collide`.
pub fn collide(args: &CollideArgs) -> Result<(), CliError> {
    let input = LawInput {
        c: args.c,
        a: args.a,
        restitution: args.restitution,
        ..args.law.input()
    };
    let resolved = input.resolve(args.v0).map_err(from_core)?;
    let tension = input.tension;
    let col = Collision::new(resolved.law, resolved.m_eff, args.v0, tension).map_err(from_core)?;
    let method = match (args.method, args.dt, args.steps_per_contact) {
        (MethodArg::Adaptive, None, None) => Method::Adaptive { rtol: args.rtol },
        (MethodArg::Adaptive, _, _) => {
            return Err(CliError::Usage(
                "--dt and --steps-per-contact need --method fixed".into(),
            ))
        }
        (MethodArg::Fixed, Some(dt), None) => Method::FixedStep { dt },
        (MethodArg::Fixed, None, Some(n)) => Method::FixedStep {
            dt: col.dt_for_steps_per_contact(n).map_err(from_core)?,
        },
        (MethodArg::Fixed, _, _) => {
            return Err(CliError::Usage(
                "--method fixed needs exactly one of --dt or --steps-per-contact".into(),
            ))
        }
    };
    let result = col
        .solve(method, args.series.is_some())
        .map_err(from_core)?;
    if let (Some(path), Some(series)) = (&args.series, &result.series) {
        write_series(path, series)?;
    }
    let json = CollideJson {
        restitution: result.restitution,
        contact_time: result.contact_time,
        max_overlap: result.max_overlap,
        max_force: result.max_force,
        min_force: result.min_force,
        dissipated_energy: result.dissipated_energy,
        outcome: outcome_name(result.outcome),
        steps: result.steps,
        force_evaluations: result.force_evaluations,
        v0: args.v0,
        m_eff: resolved.m_eff,
        method: match method {
            Method::Adaptive { .. } => "adaptive",
            Method::FixedStep { .. } => "fixed",
        },
        dt: match method {
            Method::Adaptive { .. } => None,
            Method::FixedStep { dt } => Some(dt),
        },
        law: resolved.law.describe(tension),
        calibrated_c: resolved.calibration.map(|c| c.c),
    };
    if args.json {
        print_json(&json)
    } else {
        print_collision(&json, &result, method);
        Ok(())
    }
}

fn outcome_name(o: Outcome) -> &'static str {
    match o {
        Outcome::Rebound => "rebound",
        Outcome::NoRebound => "no_rebound",
    }
}

fn print_json<T: Serialize>(value: &T) -> Result<(), CliError> {
    let s = serde_json::to_string_pretty(value).map_err(|e| CliError::Failed(e.to_string()))?;
    println!("{s}");
    Ok(())
}

fn law_line(l: &LawDescription) -> String {
    format!(
        "{} (K = {:e}, C = {:e}, alpha = {}, beta = {}, tension {})",
        l.name,
        l.k,
        l.c,
        l.alpha,
        l.beta,
        l.tension.name()
    )
}

fn print_collision(j: &CollideJson, r: &CollisionResult, method: Method) {
    println!("law                {}", law_line(&j.law));
    if let Some(c) = j.calibrated_c {
        println!("calibrated C       {c:.10e} for the target restitution");
    }
    println!("effective mass     {:.6e} kg", j.m_eff);
    println!("impact velocity    {:e} m/s", j.v0);
    match method {
        Method::Adaptive { rtol } => {
            println!("method             adaptive Dormand-Prince 5(4), rtol {rtol:e}")
        }
        Method::FixedStep { dt } => {
            println!("method             fixed-step velocity Verlet, dt {dt:.6e} s")
        }
    }
    match r.outcome {
        Outcome::Rebound => println!("restitution        {:.10}", r.restitution),
        Outcome::NoRebound => println!(
            "restitution        0 (no rebound: overdamped, e < {:e})",
            granflow_core::collision::NO_REBOUND_RESTITUTION
        ),
    }
    match r.contact_time {
        Some(t) => println!("contact time       {t:.10e} s"),
        None => println!("contact time       none (the grains never separate)"),
    }
    println!("max overlap        {:.6e} m", r.max_overlap);
    println!("max force          {:.6e} N", r.max_force);
    let reversal = if r.min_force < 0.0 {
        " (force reversal)"
    } else {
        ""
    };
    println!("min force          {:.6e} N{reversal}", r.min_force);
    println!("dissipated energy  {:.6e} J", r.dissipated_energy);
    println!(
        "cost               {} steps, {} force evaluations",
        r.steps, r.force_evaluations
    );
}

fn write_series(path: &PathBuf, s: &granflow_core::collision::TimeSeries) -> Result<(), CliError> {
    let fail = |e: std::io::Error| {
        CliError::Usage(format!("cannot write --series {}: {e}", path.display()))
    };
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(fail)?);
    writeln!(f, "time_s,overlap_m,force_n,velocity_m_per_s").map_err(fail)?;
    for i in 0..s.time.len() {
        writeln!(
            f,
            "{:e},{:e},{:e},{:e}",
            s.time[i], s.overlap[i], s.force[i], s.velocity[i]
        )
        .map_err(fail)?;
    }
    f.flush().map_err(fail)
}

/// `granflow calibrate`.
#[derive(Args, Debug)]
pub struct CalibrateArgs {
    #[command(flatten)]
    law: LawArgs,
    /// Target restitution in (0, 1].
    #[arg(long)]
    restitution: f64,
    /// Impact velocity (m/s) at which the target holds.
    #[arg(long, default_value_t = 0.6)]
    v0: f64,
    /// Print one JSON object instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct CalibrateJson {
    c: f64,
    target: f64,
    achieved: f64,
    v0: f64,
    method: &'static str,
    collisions: u32,
    velocity_independent: bool,
    m_eff: f64,
    law: LawDescription,
}

/// Run `granflow calibrate`.
pub fn calibrate_cmd(args: &CalibrateArgs) -> Result<(), CliError> {
    let input = args.law.input();
    let m_eff = input.mass_eff().map_err(from_core)?;
    let law = input.undamped_law().map_err(from_core)?;
    let cal = calibrate(law, m_eff, args.v0, input.tension, args.restitution).map_err(from_core)?;
    let (method, collisions) = match cal.method {
        CalibrationMethod::ClosedForm => ("closed_form", 0),
        CalibrationMethod::RootFinding { collisions } => ("root_finding", collisions),
    };
    let json = CalibrateJson {
        c: cal.c,
        target: cal.target,
        achieved: cal.achieved,
        v0: cal.v0,
        method,
        collisions,
        velocity_independent: law.velocity_independent(),
        m_eff,
        law: cal.law.describe(input.tension),
    };
    if args.json {
        return print_json(&json);
    }
    println!("law                {}", law_line(&json.law));
    println!("effective mass     {:.6e} kg", m_eff);
    println!("target restitution {}", cal.target);
    println!("damping C          {:.10e}", cal.c);
    println!("achieved e         {:.12}", cal.achieved);
    if json.velocity_independent {
        println!("impact velocity    any (e does not depend on it for this law, Eq. 6)");
    } else {
        println!(
            "impact velocity    {:e} m/s (e depends on it for this law)",
            cal.v0
        );
    }
    match cal.method {
        CalibrationMethod::ClosedForm => println!("method             closed form (Eqs. 2-3)"),
        CalibrationMethod::RootFinding { collisions } => {
            println!("method             root finding on C, {collisions} collisions solved")
        }
    }
    let _ = cal.law.stiffness();
    Ok(())
}
