//! Hertz spring with nonlinear damping (paper Eq. 1 with alpha = 3/2).

use super::NormalLaw;
use crate::error::{non_negative, positive, Error, Result};

/// Damping exponent of [`Hertz`]; the two values of the paper are evaluated
/// with square roots instead of `powf`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum HertzDamping {
    /// beta = 1/4 (Tsuji et al. 1992; Zhang & Whiten 1996): restitution
    /// independent of impact velocity (paper Eq. 6).
    Quarter,
    /// beta = 1/2 (Kuwabara & Kono 1987; Brilliantov et al. 1996): the
    /// viscoelastic law `C = (3/2) A K` of paper Eq. 7.
    Half,
    /// Any other exponent beta >= 0.
    Other(f64),
}

impl HertzDamping {
    /// The exponent beta as a number.
    pub fn beta(self) -> f64 {
        match self {
            HertzDamping::Quarter => 0.25,
            HertzDamping::Half => 0.5,
            HertzDamping::Other(b) => b,
        }
    }

    /// `x^beta` for `x > 0`.
    #[inline(always)]
    pub fn pow(self, x: f64) -> f64 {
        match self {
            HertzDamping::Quarter => x.sqrt().sqrt(),
            HertzDamping::Half => x.sqrt(),
            HertzDamping::Other(b) => x.powf(b),
        }
    }
}

/// Hertz spring with `x^beta` damping, `F = K x^(3/2) + C x^beta xdot`.
///
/// `k` in N/m^1.5 (from material data see [`super::material::hertz_stiffness`]),
/// `c` in N s/m^(1 + beta). With beta = 1/2, `C = (3/2) A K` (paper Eq. 7,
/// see [`super::material::damping_from_a`]).
///
/// ```
/// use granflow_core::contact::{Hertz, NormalLaw};
/// let law = Hertz::new(1.0e6, 75.26, 0.5).unwrap();
/// // x = 1e-4 m: K x^1.5 = 1 N; C sqrt(x) xdot = 75.26 * 0.01 * 0.6 = 0.45156 N.
/// assert!((law.force(1.0e-4, 0.6) - 1.45156).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hertz {
    /// Stiffness K (N/m^1.5).
    pub k: f64,
    /// Damping C (N s/m^(1+beta)).
    pub c: f64,
    /// Damping exponent beta.
    pub damping_exponent: HertzDamping,
}

impl Hertz {
    /// A validated Hertz law: `k > 0`, `c >= 0`, `0 <= beta <= 4`.
    pub fn new(k: f64, c: f64, beta: f64) -> Result<Self> {
        let damping_exponent = if beta == 0.25 {
            HertzDamping::Quarter
        } else if beta == 0.5 {
            HertzDamping::Half
        } else if beta.is_finite() && (0.0..=4.0).contains(&beta) {
            HertzDamping::Other(beta)
        } else {
            return Err(Error::invalid("beta", beta, "a damping exponent in [0, 4]"));
        };
        Ok(Hertz {
            k: positive("k", k)?,
            c: non_negative("c", c)?,
            damping_exponent,
        })
    }
}

impl NormalLaw for Hertz {
    #[inline(always)]
    fn force(&self, x: f64, xdot: f64) -> f64 {
        let sx = x.sqrt();
        self.k * x * sx + self.c * self.damping_exponent.pow(x) * xdot
    }
    #[inline(always)]
    fn force_lanes(&self, x: [f64; 4], xdot: [f64; 4]) -> [f64; 4] {
        let pow: [f64; 4] = match self.damping_exponent {
            HertzDamping::Quarter => x.map(|x| x.sqrt().sqrt()),
            HertzDamping::Half => x.map(f64::sqrt),
            HertzDamping::Other(b) => x.map(|x| x.powf(b)),
        };
        std::array::from_fn(|k| self.k * x[k] * x[k].sqrt() + self.c * pow[k] * xdot[k])
    }
    #[inline(always)]
    fn elastic_force(&self, x: f64) -> f64 {
        self.k * x * x.sqrt()
    }
    fn alpha(&self) -> f64 {
        1.5
    }
    fn beta(&self) -> f64 {
        self.damping_exponent.beta()
    }
    fn stiffness(&self) -> f64 {
        self.k
    }
    fn damping(&self) -> f64 {
        self.c
    }
    fn with_damping(&self, c: f64) -> Self {
        Hertz { c, ..*self }
    }
}
