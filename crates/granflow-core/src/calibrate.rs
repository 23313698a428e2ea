//! Damping for a target restitution, and contact times for choosing `dt`
//! (paper Table 1, Eqs. 2–3; DESIGN.md §1.2–1.3).
//!
//! * Linear law with force reversal allowed: the closed form of Eqs. 2–3.
//! * Any other (alpha, beta) or clamped tension: bracketed root finding on
//!   `ln C` (Illinois regula falsi) with the adaptive collision solver, which
//!   is accurate to ~1e-10 in restitution; the restitution falls monotonically
//!   as C grows. For velocity-independent laws (Eq. 6) the result does not
//!   depend on `v0`; otherwise it is the damping at that impact velocity.

use crate::collision::{Collision, Method, Outcome};
use crate::contact::{material, NormalLaw, Tension};
use crate::error::{Error, Result};

/// How a calibration was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationMethod {
    /// Closed form (linear law, Eqs. 2–3; or e = 1, C = 0).
    ClosedForm,
    /// Root finding with this many collision solves.
    RootFinding {
        /// Number of collisions solved.
        collisions: u32,
    },
}

/// The damping that gives a target restitution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration<L: NormalLaw> {
    /// The law with the calibrated damping.
    pub law: L,
    /// The damping C (N s/m^(1+beta)).
    pub c: f64,
    /// The requested restitution.
    pub target: f64,
    /// The restitution the adaptive solver gives with `c`.
    pub achieved: f64,
    /// Impact velocity used (m/s).
    pub v0: f64,
    /// Closed form or root finding.
    pub method: CalibrationMethod,
}

/// Restitution of `law` at `v0` with the default adaptive solver (0 when the
/// grains do not rebound).
pub fn restitution<L: NormalLaw>(law: L, m_eff: f64, v0: f64, tension: Tension) -> Result<f64> {
    let r = Collision::new(law, m_eff, v0, tension)?.solve(Method::default(), false)?;
    Ok(match r.outcome {
        Outcome::Rebound => r.restitution,
        Outcome::NoRebound => 0.0,
    })
}

/// The damping C of `law` (its own C is ignored) that gives restitution
/// `target` in (0, 1] at impact velocity `v0` (m/s) for effective mass
/// `m_eff` (kg).
///
/// ```
/// use granflow_core::calibrate::calibrate;
/// use granflow_core::contact::{material::sphere_mass, Hertz, Tension};
/// let m_eff = sphere_mass(0.01, 1000.0) / 2.0;
/// let law = Hertz::new(1.0e6, 0.0, 0.25).unwrap();
/// let cal = calibrate(law, m_eff, 0.6, Tension::Allowed, 0.6).unwrap();
/// assert!((cal.c - 5.8066).abs() < 1e-4); // paper Table 1 prints 5.80
/// ```
pub fn calibrate<L: NormalLaw>(
    law: L,
    m_eff: f64,
    v0: f64,
    tension: Tension,
    target: f64,
) -> Result<Calibration<L>> {
    if !(target.is_finite() && target > 0.0 && target <= 1.0) {
        return Err(Error::invalid(
            "restitution",
            target,
            "a restitution in (0, 1]",
        ));
    }
    // Validates m_eff and v0.
    let probe = Collision::new(law.with_damping(0.0), m_eff, v0, tension)?;
    let done = |c: f64, achieved: f64, method| Calibration {
        law: law.with_damping(c),
        c,
        target,
        achieved,
        v0,
        method,
    };
    if target == 1.0 {
        return Ok(done(0.0, 1.0, CalibrationMethod::ClosedForm));
    }
    if law.alpha() == 1.0 && law.beta() == 0.0 && tension == Tension::Allowed {
        let c = material::linear_damping(target, m_eff, law.stiffness());
        let achieved = material::linear_restitution(c, m_eff, law.stiffness());
        return Ok(done(c, achieved, CalibrationMethod::ClosedForm));
    }

    let mut collisions = 0u32;
    let mut e_of = |ln_c: f64| -> Result<f64> {
        collisions += 1;
        restitution(law.with_damping(ln_c.exp()), m_eff, v0, tension)
    };
    // Damping scale: C_s x_s^beta v0 ~ m_eff v0 / t_s.
    let c_scale = m_eff / (probe.time_scale() * probe.overlap_scale().powf(law.beta()));
    let mut u = c_scale.ln();
    let mut e = e_of(u)?;
    let (mut lo, mut e_lo, mut hi, mut e_hi); // lo: e > target, hi: e <= target
    if e > target {
        (lo, e_lo) = (u, e);
        loop {
            u += 4f64.ln();
            e = e_of(u)?;
            if e <= target {
                (hi, e_hi) = (u, e);
                break;
            }
            (lo, e_lo) = (u, e);
            if u > lo + 200.0 || u > 700.0 {
                return Err(Error::Unreachable(format!(
                    "no damping up to C = {:e} gives restitution {target} (e = {e})",
                    u.exp()
                )));
            }
        }
    } else {
        (hi, e_hi) = (u, e);
        loop {
            u -= 4f64.ln();
            e = e_of(u)?;
            if e > target {
                (lo, e_lo) = (u, e);
                break;
            }
            (hi, e_hi) = (u, e);
        }
    }
    // Illinois regula falsi on f(u) = e(exp u) - target.
    let (mut f_lo, mut f_hi) = (e_lo - target, e_hi - target);
    let mut side = 0i8;
    let mut best = (lo, e_lo);
    for _ in 0..200 {
        if hi - lo < 1e-14 * hi.abs().max(1.0) {
            break;
        }
        let mut m = hi - f_hi * (hi - lo) / (f_hi - f_lo);
        if !(m > lo && m < hi) {
            m = 0.5 * (lo + hi);
        }
        let em = e_of(m)?;
        let fm = em - target;
        if (fm.abs()) < (best.1 - target).abs() {
            best = (m, em);
        }
        if fm.abs() <= 1e-13 * target {
            best = (m, em);
            break;
        }
        if fm > 0.0 {
            lo = m;
            f_lo = fm;
            if side == 1 {
                f_hi *= 0.5;
            }
            side = 1;
        } else {
            hi = m;
            f_hi = fm;
            if side == -1 {
                f_lo *= 0.5;
            }
            side = -1;
        }
    }
    if (best.1 - target).abs() > 1e-8 {
        return Err(Error::NoConvergence(format!(
            "calibration reached e = {} for target {target}",
            best.1
        )));
    }
    Ok(done(
        best.0.exp(),
        best.1,
        CalibrationMethod::RootFinding { collisions },
    ))
}

/// Contact time (s) of `law` at impact velocity `v0` from the adaptive solver;
/// an error when the grains never separate.
///
/// ```
/// use granflow_core::calibrate::contact_time;
/// use granflow_core::contact::{material::*, Linear, Tension};
/// let m_eff = sphere_mass(0.01, 1000.0) / 2.0;
/// let law = Linear::new(1.0e4, 0.52).unwrap();
/// let t = contact_time(law, m_eff, 0.6, Tension::Allowed).unwrap();
/// let exact = linear_contact_time(0.52, m_eff, 1.0e4).unwrap();
/// assert!((t - exact).abs() < 1e-9 * exact);
/// ```
pub fn contact_time<L: NormalLaw>(law: L, m_eff: f64, v0: f64, tension: Tension) -> Result<f64> {
    let r = Collision::new(law, m_eff, v0, tension)?.solve(Method::default(), false)?;
    r.contact_time.ok_or_else(|| {
        Error::Unreachable("the grains never separate (overdamped): no contact time".into())
    })
}
