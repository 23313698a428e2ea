//! The general power law of Ramirez et al. (1999), paper Eq. 1.

use super::NormalLaw;
use crate::error::{non_negative, positive, Error, Result};

/// General power law `F = K x^alpha + C x^beta xdot` (paper Eq. 1).
///
/// `k` in N/m^alpha, `c` in N s/m^(1+beta); `0 < alpha <= 4`, `0 <= beta <= 4`.
///
/// ```
/// use granflow_core::contact::{NormalLaw, PowerLaw};
/// let law = PowerLaw::new(2.0, 3.0, 2.0, 1.0).unwrap();
/// // 2 * 0.5^2 + 3 * 0.5 * 0.1 = 0.5 + 0.15
/// assert!((law.force(0.5, 0.1) - 0.65).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PowerLaw {
    /// Stiffness K (N/m^alpha).
    pub k: f64,
    /// Damping C (N s/m^(1+beta)).
    pub c: f64,
    /// Stiffness exponent alpha.
    pub alpha: f64,
    /// Damping exponent beta.
    pub beta: f64,
}

impl PowerLaw {
    /// A validated power law.
    pub fn new(k: f64, c: f64, alpha: f64, beta: f64) -> Result<Self> {
        if !(alpha.is_finite() && alpha > 0.0 && alpha <= 4.0) {
            return Err(Error::invalid(
                "alpha",
                alpha,
                "a stiffness exponent in (0, 4]",
            ));
        }
        if !(beta.is_finite() && (0.0..=4.0).contains(&beta)) {
            return Err(Error::invalid("beta", beta, "a damping exponent in [0, 4]"));
        }
        Ok(PowerLaw {
            k: positive("k", k)?,
            c: non_negative("c", c)?,
            alpha,
            beta,
        })
    }
}

impl NormalLaw for PowerLaw {
    #[inline(always)]
    fn force(&self, x: f64, xdot: f64) -> f64 {
        self.k * x.powf(self.alpha) + self.c * x.powf(self.beta) * xdot
    }
    #[inline(always)]
    fn elastic_force(&self, x: f64) -> f64 {
        self.k * x.powf(self.alpha)
    }
    fn alpha(&self) -> f64 {
        self.alpha
    }
    fn beta(&self) -> f64 {
        self.beta
    }
    fn stiffness(&self) -> f64 {
        self.k
    }
    fn damping(&self) -> f64 {
        self.c
    }
    fn with_damping(&self, c: f64) -> Self {
        PowerLaw { c, ..*self }
    }
}
