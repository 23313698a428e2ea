//! Two-body normal collision `m_eff x'' = -F(x, x')` from first contact to
//! separation (paper Eq. 1, Fig. 1, Table 1).
//!
//! The collision starts at `x = 0`, `xdot = v0 > 0` and ends
//! * with [`Tension::Allowed`] when the overlap returns to zero (the paper's
//!   convention), or
//! * with [`Tension::Clamped`] when the force returns to zero (the grains then
//!   separate freely at the velocity they have).
//!
//! The restitution is `e = -xdot_end / v0`. Two methods:
//! * [`Method::Adaptive`]: Dormand–Prince 5(4) with error control and exact
//!   location of the end of contact (and of the maximum overlap) by root
//!   finding on the step length; accurate to ~1e-10 in `e` at `rtol = 1e-12`.
//! * [`Method::FixedStep`]: the velocity-Verlet step of the bulk engine
//!   ([`crate::integrate`]) at a given `dt`, the contact ending on the first step
//!   whose overlap is `<= 0`: this shows what a DEM time step costs in accuracy.
//!
//! A contact so strongly damped that it never rebounds is detected by an
//! energy bound: the mechanical energy `m v^2/2 + K x^(alpha+1)/(alpha+1)` only
//! decreases (the damping power `-C x^beta xdot^2` is never positive), and it
//! bounds the kinetic energy at separation. Once it is below
//! `NO_REBOUND_RESTITUTION^2` times the impact energy, the result is
//! [`Outcome::NoRebound`] with `e = 0` (to that bound).

mod dopri;
mod fixed;

use crate::contact::{material, NormalLaw, Tension};
use crate::error::{positive, Error, Result};

/// Restitution below which a collision is reported as not rebounding.
pub const NO_REBOUND_RESTITUTION: f64 = 1e-10;

/// Default relative tolerance of the adaptive method.
pub const DEFAULT_RTOL: f64 = 1e-12;

/// A two-body normal collision problem.
#[derive(Debug, Clone, Copy)]
pub struct Collision<L: NormalLaw> {
    /// The normal contact law.
    pub law: L,
    /// Effective mass `m_i m_j / (m_i + m_j)` (kg).
    pub m_eff: f64,
    /// Impact velocity (m/s), the overlap rate at first contact.
    pub v0: f64,
    /// Force reversal allowed (paper) or clamped.
    pub tension: Tension,
}

/// How to integrate the collision.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Error-controlled Dormand–Prince 5(4) with exact event location.
    Adaptive {
        /// Relative tolerance on overlap and velocity (absolute parts scaled
        /// by the elastic maximum overlap and by v0).
        rtol: f64,
    },
    /// The bulk engine's velocity-Verlet step with a fixed `dt` (s).
    FixedStep {
        /// Time step (s).
        dt: f64,
    },
}

impl Default for Method {
    fn default() -> Self {
        Method::Adaptive { rtol: DEFAULT_RTOL }
    }
}

/// Did the grains separate?
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The grains separated with `e > NO_REBOUND_RESTITUTION`.
    Rebound,
    /// Overdamped: the remaining energy bounds `e` below `NO_REBOUND_RESTITUTION`.
    NoRebound,
}

/// Time series of a collision (paper Fig. 1), one entry per integrator step.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimeSeries {
    /// Time since first contact (s).
    pub time: Vec<f64>,
    /// Overlap x (m).
    pub overlap: Vec<f64>,
    /// Normal force F (N), after the tension rule.
    pub force: Vec<f64>,
    /// Relative normal velocity xdot (m/s), positive while approaching.
    pub velocity: Vec<f64>,
}

impl TimeSeries {
    fn push(&mut self, t: f64, x: f64, f: f64, v: f64) {
        self.time.push(t);
        self.overlap.push(x);
        self.force.push(f);
        self.velocity.push(v);
    }
}

/// Everything measured on one collision.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionResult {
    /// Rebound or not.
    pub outcome: Outcome,
    /// Coefficient of restitution `-xdot_end / v0` (0 for no rebound).
    pub restitution: f64,
    /// Contact duration (s); `None` when the grains never separate.
    pub contact_time: Option<f64>,
    /// Maximum overlap (m).
    pub max_overlap: f64,
    /// Maximum normal force (N).
    pub max_force: f64,
    /// Most negative normal force (N): `< 0` when the force reverses, else the
    /// smallest force seen during contact.
    pub min_force: f64,
    /// Energy dissipated by the damping (J), `m_eff v0^2 (1 - e^2) / 2`.
    pub dissipated_energy: f64,
    /// Integrator steps taken (accepted and rejected).
    pub steps: u64,
    /// Force evaluations (the cost).
    pub force_evaluations: u64,
    /// The time series, when requested.
    pub series: Option<TimeSeries>,
}

impl<L: NormalLaw> Collision<L> {
    /// A validated collision problem: `m_eff > 0` and `v0 > 0`.
    pub fn new(law: L, m_eff: f64, v0: f64, tension: Tension) -> Result<Self> {
        positive("mass_eff", m_eff)?;
        positive("v0", v0)?;
        Ok(Collision {
            law,
            m_eff,
            v0,
            tension,
        })
    }

    /// Normal force (N) after the tension rule; zero when not in contact.
    /// `x = 0` with `v > 0` is the first instant of contact.
    #[inline]
    pub fn force(&self, x: f64, v: f64) -> f64 {
        // At x = 0 the contact is starting when the grains approach.
        if x > 0.0 || (x == 0.0 && v > 0.0) {
            self.tension.apply(self.law.force(x, v))
        } else {
            0.0
        }
    }

    /// Relative acceleration `xddot = -F / m_eff` (m/s^2).
    #[inline]
    fn acceleration(&self, x: f64, v: f64) -> f64 {
        -self.force(x, v) / self.m_eff
    }

    /// Mechanical energy `m v^2/2 + W(x)` (J).
    fn energy(&self, x: f64, v: f64) -> f64 {
        0.5 * self.m_eff * v * v + self.law.elastic_energy(x.max(0.0))
    }

    /// Impact energy `m v0^2 / 2` (J).
    fn impact_energy(&self) -> f64 {
        0.5 * self.m_eff * self.v0 * self.v0
    }

    /// Overlap scale: the maximum overlap of the undamped collision (m).
    pub fn overlap_scale(&self) -> f64 {
        material::elastic_max_overlap(self.law.alpha(), self.law.stiffness(), self.m_eff, self.v0)
    }

    /// Time scale: the contact time of the undamped collision (s).
    pub fn time_scale(&self) -> f64 {
        material::elastic_contact_time(self.law.alpha(), self.law.stiffness(), self.m_eff, self.v0)
    }

    /// The end-of-contact event function: positive during contact, crossing
    /// zero at separation (overlap for allowed tension, force for clamped).
    fn end_event(&self, x: f64, v: f64) -> f64 {
        match self.tension {
            Tension::Allowed => x,
            Tension::Clamped => {
                if x > 0.0 {
                    self.law.force(x, v)
                } else {
                    x
                }
            }
        }
    }

    /// Solve the collision with `method`; `record` keeps the time series.
    pub fn solve(&self, method: Method, record: bool) -> Result<CollisionResult> {
        match method {
            Method::Adaptive { rtol } => {
                if !(rtol.is_finite() && (1e-14..=1e-3).contains(&rtol)) {
                    return Err(Error::invalid("rtol", rtol, "a tolerance in [1e-14, 1e-3]"));
                }
                dopri::solve(self, rtol, record)
            }
            Method::FixedStep { dt } => {
                positive("dt", dt)?;
                if dt > 0.5 * self.time_scale() {
                    return Err(Error::invalid(
                        "dt",
                        dt,
                        "a time step below half the undamped contact time",
                    ));
                }
                fixed::solve(self, dt, record)
            }
        }
    }

    /// The fixed time step `dt = t_c / n` (s) that resolves this collision's
    /// own contact time (from the adaptive solver) with `n` steps; `n >= 2`.
    pub fn dt_for_steps_per_contact(&self, n: f64) -> Result<f64> {
        if !(n.is_finite() && n >= 2.0) {
            return Err(Error::invalid(
                "steps_per_contact",
                n,
                "a number of steps >= 2",
            ));
        }
        let r = self.solve(Method::default(), false)?;
        let tc = r.contact_time.ok_or_else(|| {
            Error::Unreachable("the grains never separate: no contact time to divide".into())
        })?;
        Ok(tc / n)
    }

    /// Assemble the result from the end state.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        outcome: Outcome,
        v_end: f64,
        x_end: f64,
        t_end: f64,
        extremes: Extremes,
        steps: u64,
        force_evaluations: u64,
        series: Option<TimeSeries>,
    ) -> CollisionResult {
        let (restitution, contact_time, remaining) = match outcome {
            Outcome::Rebound => (
                (-v_end / self.v0).max(0.0),
                Some(t_end),
                self.energy(0.0, v_end),
            ),
            Outcome::NoRebound => (0.0, None, self.energy(x_end, v_end)),
        };
        CollisionResult {
            outcome,
            restitution,
            contact_time,
            max_overlap: extremes.max_overlap,
            max_force: extremes.max_force,
            min_force: extremes.min_force,
            dissipated_energy: self.impact_energy() - remaining,
            steps,
            force_evaluations,
            series,
        }
    }
}

/// Running extremes of a collision.
#[derive(Debug, Clone, Copy)]
struct Extremes {
    max_overlap: f64,
    max_force: f64,
    min_force: f64,
}

impl Extremes {
    fn new() -> Self {
        Extremes {
            max_overlap: 0.0,
            max_force: f64::NEG_INFINITY,
            min_force: f64::INFINITY,
        }
    }
    fn update(&mut self, x: f64, f: f64) {
        self.max_overlap = self.max_overlap.max(x);
        self.max_force = self.max_force.max(f);
        self.min_force = self.min_force.min(f);
    }
}

/// Collide with the default adaptive method and no time series: the common call.
pub fn collide<L: NormalLaw>(
    law: L,
    m_eff: f64,
    v0: f64,
    tension: Tension,
) -> Result<CollisionResult> {
    Collision::new(law, m_eff, v0, tension)?.solve(Method::default(), false)
}
