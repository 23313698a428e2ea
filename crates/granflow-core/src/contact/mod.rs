//! Normal contact laws between two grains (Ji & Shen 2006, Eq. 1).
//!
//! Every law is a small `Copy` parameter struct implementing [`NormalLaw`]:
//!
//! ```text
//! F(x, xdot) = K x^alpha + C x^beta xdot
//! ```
//!
//! with overlap `x = r_i + r_j - |r_i - r_j|` (m, contact while `x > 0`), overlap
//! rate `xdot = -(v_i - v_j)·n` (m/s, positive while approaching) and `F` (N) the
//! repulsive normal force on grain i along `n = (r_i - r_j)/|r_i - r_j|`.
//!
//! | law | alpha | beta | units of K | units of C |
//! |---|---|---|---|---|
//! | [`Linear`] spring–dashpot | 1 | 0 | N/m | N s/m |
//! | [`Hertz`] beta = 1/4 (Tsuji, Zhang–Whiten) | 3/2 | 1/4 | N/m^1.5 | N s/m^1.25 |
//! | [`Hertz`] beta = 1/2 (Kuwabara–Kono) | 3/2 | 1/2 | N/m^1.5 | N s/m^1.5 |
//! | [`PowerLaw`] | any > 0 | any >= 0 | N/m^alpha | N s/m^(1+beta) |
//!
//! The force may become negative (attractive) near the end of a damped contact:
//! the paper allows this "force reversal" and so does [`Tension::Allowed`], the
//! default. [`Tension::Clamped`] clamps the force at zero instead.
//!
//! The engine is generic over `L: NormalLaw` and monomorphised per law; the
//! [`Law`] enum is what configuration builds and matches on once per run.

mod hertz;
pub mod input;
mod linear;
pub mod material;
mod power;

pub use hertz::{Hertz, HertzDamping};
pub use input::{LawInput, ResolvedLaw};
pub use linear::Linear;
pub use power::PowerLaw;

use crate::error::{Error, Result};

/// A normal force law `F(x, xdot)` between two grains (paper Eq. 1).
pub trait NormalLaw: Copy + Send + Sync + std::fmt::Debug {
    /// Total normal force `K x^alpha + C x^beta xdot` in N for overlap `x > 0`
    /// (m) and overlap rate `xdot` (m/s). Callers guarantee `x > 0`; the
    /// result can be negative (force reversal) unless clamped by [`Tension`].
    fn force(&self, overlap: f64, overlap_rate: f64) -> f64;

    /// [`force`](Self::force) of four contacts, lane by lane: the same
    /// operations in the same order, so the same bits (used by the
    /// four-wide pair kernel, [`crate::simd`]). Laws whose per-contact
    /// code has a branch on a constant (Hertz's damping exponent) override
    /// it to take the branch once for the four.
    #[inline(always)]
    fn force_lanes(&self, overlap: [f64; 4], overlap_rate: [f64; 4]) -> [f64; 4] {
        std::array::from_fn(|k| self.force(overlap[k], overlap_rate[k]))
    }

    /// Elastic part `K x^alpha` in N.
    fn elastic_force(&self, overlap: f64) -> f64;

    /// Elastic energy `K x^(alpha+1) / (alpha+1)` in J.
    fn elastic_energy(&self, overlap: f64) -> f64 {
        self.elastic_force(overlap) * overlap / (self.alpha() + 1.0)
    }

    /// Stiffness exponent alpha.
    fn alpha(&self) -> f64;
    /// Damping exponent beta.
    fn beta(&self) -> f64;
    /// Stiffness K in N/m^alpha.
    fn stiffness(&self) -> f64;
    /// Damping C in N s/m^(1+beta).
    fn damping(&self) -> f64;
    /// The same law with damping `c` (used by calibration).
    fn with_damping(&self, c: f64) -> Self;
}

/// What happens when the damped force becomes attractive near the end of a
/// contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Tension {
    /// The force may become negative; the contact ends when the overlap
    /// returns to zero. This is the paper's convention (reproduces Table 1).
    #[default]
    Allowed,
    /// The force is clamped at `>= 0`; the contact ends when the force returns
    /// to zero (the grains then separate freely).
    Clamped,
}

impl Tension {
    /// Apply the tension rule to a raw force `f` (N).
    #[inline(always)]
    pub fn apply(self, f: f64) -> f64 {
        match self {
            Tension::Allowed => f,
            Tension::Clamped => f.max(0.0),
        }
    }

    /// The user-facing name (`"allowed"` or `"clamped"`).
    pub fn name(self) -> &'static str {
        match self {
            Tension::Allowed => "allowed",
            Tension::Clamped => "clamped",
        }
    }
}

/// One of the contact laws, chosen at run time. Matching on it once and
/// calling generic code with the inner law monomorphises the force loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// Linear spring–dashpot.
    Linear(Linear),
    /// Hertz spring with `x^beta` damping.
    Hertz(Hertz),
    /// General power law.
    Power(PowerLaw),
}

impl Law {
    /// The law's user-facing name: `"linear"`, `"hertz"` or `"power"`.
    pub fn name(&self) -> &'static str {
        match self {
            Law::Linear(_) => "linear",
            Law::Hertz(_) => "hertz",
            Law::Power(_) => "power",
        }
    }

    /// Build a law from its user-facing name and parameters, validating
    /// every value. `alpha` is only accepted for `power`; `beta` is required
    /// for `power`, optional for `hertz` (default 1/2 is *not* assumed: it
    /// must be given) and rejected for `linear` unless it is 0.
    pub fn from_parts(
        name: &str,
        k: f64,
        c: f64,
        alpha: Option<f64>,
        beta: Option<f64>,
    ) -> Result<Law> {
        match name {
            "linear" => {
                if let Some(a) = alpha.filter(|a| *a != 1.0) {
                    return Err(Error::invalid("alpha", a, "1 (or nothing) for law linear"));
                }
                if let Some(b) = beta.filter(|b| *b != 0.0) {
                    return Err(Error::invalid("beta", b, "0 (or nothing) for law linear"));
                }
                Ok(Law::Linear(Linear::new(k, c)?))
            }
            "hertz" => {
                if let Some(a) = alpha.filter(|a| *a != 1.5) {
                    return Err(Error::invalid("alpha", a, "1.5 (or nothing) for law hertz"));
                }
                let beta = beta.ok_or(Error::MissingParameter {
                    name: "beta",
                    expected: "a damping exponent >= 0 for law hertz (0.25 or 0.5 in the paper)",
                })?;
                Ok(Law::Hertz(Hertz::new(k, c, beta)?))
            }
            "power" => {
                let alpha = alpha.ok_or(Error::MissingParameter {
                    name: "alpha",
                    expected: "a stiffness exponent > 0 for law power",
                })?;
                let beta = beta.ok_or(Error::MissingParameter {
                    name: "beta",
                    expected: "a damping exponent >= 0 for law power",
                })?;
                Ok(Law::Power(PowerLaw::new(k, c, alpha, beta)?))
            }
            _ => Err(Error::InvalidParameter {
                name: "law",
                value: name.to_string(),
                allowed: "one of linear, hertz, power",
            }),
        }
    }

    /// The law's name and parameters, for output files and messages.
    pub fn describe(&self, tension: Tension) -> LawDescription {
        LawDescription {
            name: self.name(),
            k: self.stiffness(),
            c: self.damping(),
            alpha: self.alpha(),
            beta: self.beta(),
            tension,
        }
    }

    /// True when the restitution does not depend on impact velocity,
    /// `2(beta - alpha) + (1 + alpha) = 0` (paper Eq. 6).
    pub fn velocity_independent(&self) -> bool {
        velocity_exponent(self.alpha(), self.beta()).abs() < 1e-12
    }
}

/// A law's name and parameters as written to JSON (`law` object of
/// `collide --json`, `calibrate --json` and `summary.json`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LawDescription {
    /// `linear`, `hertz` or `power`.
    pub name: &'static str,
    /// Stiffness K (N/m^alpha).
    pub k: f64,
    /// Damping C (N s/m^(1+beta)).
    pub c: f64,
    /// Stiffness exponent.
    pub alpha: f64,
    /// Damping exponent.
    pub beta: f64,
    /// `allowed` (force reversal, the paper) or `clamped`.
    pub tension: Tension,
}

/// Exponent of the impact velocity in the Ramirez et al. (1999) damping
/// parameter `delta(v) ~ v^(2(beta - alpha)/(1 + alpha) + 1)` (paper Eq. 5).
/// Zero means a velocity-independent restitution (Eq. 6).
///
/// ```
/// use granflow_core::contact::velocity_exponent;
/// assert_eq!(velocity_exponent(1.0, 0.0), 0.0);   // linear
/// assert_eq!(velocity_exponent(1.5, 0.25), 0.0);  // Hertz, beta = 1/4
/// assert!((velocity_exponent(1.5, 0.5) - 0.2).abs() < 1e-15); // beta = 1/2
/// ```
pub fn velocity_exponent(alpha: f64, beta: f64) -> f64 {
    2.0 * (beta - alpha) / (1.0 + alpha) + 1.0
}

impl NormalLaw for Law {
    #[inline]
    fn force(&self, x: f64, xdot: f64) -> f64 {
        match self {
            Law::Linear(l) => l.force(x, xdot),
            Law::Hertz(l) => l.force(x, xdot),
            Law::Power(l) => l.force(x, xdot),
        }
    }
    fn elastic_force(&self, x: f64) -> f64 {
        match self {
            Law::Linear(l) => l.elastic_force(x),
            Law::Hertz(l) => l.elastic_force(x),
            Law::Power(l) => l.elastic_force(x),
        }
    }
    fn alpha(&self) -> f64 {
        match self {
            Law::Linear(l) => l.alpha(),
            Law::Hertz(l) => l.alpha(),
            Law::Power(l) => l.alpha(),
        }
    }
    fn beta(&self) -> f64 {
        match self {
            Law::Linear(l) => l.beta(),
            Law::Hertz(l) => l.beta(),
            Law::Power(l) => l.beta(),
        }
    }
    fn stiffness(&self) -> f64 {
        match self {
            Law::Linear(l) => l.k,
            Law::Hertz(l) => l.k,
            Law::Power(l) => l.k,
        }
    }
    fn damping(&self) -> f64 {
        match self {
            Law::Linear(l) => l.c,
            Law::Hertz(l) => l.c,
            Law::Power(l) => l.c,
        }
    }
    fn with_damping(&self, c: f64) -> Self {
        match self {
            Law::Linear(l) => Law::Linear(l.with_damping(c)),
            Law::Hertz(l) => Law::Hertz(l.with_damping(c)),
            Law::Power(l) => Law::Power(l.with_damping(c)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn named_laws_are_special_cases_of_the_power_law() {
        let cases = [
            (
                Law::from_parts("linear", 1e4, 0.52, None, None).unwrap(),
                1.0,
                0.0,
            ),
            (
                Law::from_parts("hertz", 1e6, 5.8, None, Some(0.25)).unwrap(),
                1.5,
                0.25,
            ),
            (
                Law::from_parts("hertz", 1e6, 75.26, None, Some(0.5)).unwrap(),
                1.5,
                0.5,
            ),
            (
                Law::from_parts("hertz", 1e6, 3.0, None, Some(0.3)).unwrap(),
                1.5,
                0.3,
            ),
        ];
        for (law, alpha, beta) in cases {
            let p = PowerLaw::new(law.stiffness(), law.damping(), alpha, beta).unwrap();
            for &(x, v) in &[(1e-5, 0.6), (3e-5, -0.2), (1e-4, 0.0), (7e-7, 1.3)] {
                let a = law.force(x, v);
                let b = p.force(x, v);
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs().max(1e-300),
                    "{law:?} {a} {b}"
                );
            }
        }
    }

    #[test]
    fn bad_parameters_name_the_field() {
        let e = Law::from_parts("linear", -1.0, 0.5, None, None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid value -1 for `k`: expected a finite number > 0"
        );
        let e = Law::from_parts("hertz", 1e6, 0.5, None, None).unwrap_err();
        assert!(e.to_string().contains("`beta`"), "{e}");
        let e = Law::from_parts("spring", 1e6, 0.5, None, None).unwrap_err();
        assert_eq!(
            e.to_string(),
            "invalid value spring for `law`: expected one of linear, hertz, power"
        );
        let e = Law::from_parts("power", 1e6, -0.5, Some(1.2), Some(0.1)).unwrap_err();
        assert!(e.to_string().contains("`c`"), "{e}");
        let e = Law::from_parts("power", 1e6, 0.5, Some(0.0), Some(0.1)).unwrap_err();
        assert!(e.to_string().contains("`alpha`"), "{e}");
    }

    #[test]
    fn clamped_tension_never_attracts() {
        let law = Linear::new(1e4, 2.0).unwrap();
        let f = law.force(1e-6, -0.5);
        assert!(f < 0.0);
        assert_eq!(Tension::Clamped.apply(f), 0.0);
        assert_eq!(Tension::Allowed.apply(f), f);
    }

    #[test]
    fn elastic_energy_is_the_integral_of_the_elastic_force() {
        let law = PowerLaw::new(1e6, 0.0, 1.5, 0.5).unwrap();
        // Simpson's rule on K x^1.5 over [0, 1e-4].
        let n = 2000;
        let h = 1e-4 / n as f64;
        let mut s = 0.0;
        for i in 0..=n {
            let w = if i == 0 || i == n {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            s += w * law.elastic_force(i as f64 * h);
        }
        s *= h / 3.0;
        let exact = law.elastic_energy(1e-4);
        assert!((s - exact).abs() < 1e-9 * exact, "{s} {exact}");
    }
}
