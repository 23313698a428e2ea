//! Linear spring–dashpot (paper Eq. 1 with alpha = 1, beta = 0).

use super::NormalLaw;
use crate::error::{non_negative, positive, Result};

/// Linear spring–dashpot `F = K x + C xdot`.
///
/// `k` in N/m, `c` in N s/m. The damping acts from the first instant of
/// contact, so the initial force is `C v0 != 0` (the paper's criticism).
///
/// ```
/// use granflow_core::contact::{Linear, NormalLaw};
/// let law = Linear::new(1.0e4, 0.52).unwrap();
/// // 1e-4 m overlap closing at 0.6 m/s: 1 N spring + 0.312 N dashpot.
/// assert!((law.force(1.0e-4, 0.6) - 1.312).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linear {
    /// Stiffness K (N/m).
    pub k: f64,
    /// Damping C (N s/m).
    pub c: f64,
}

impl Linear {
    /// A validated linear law: `k > 0`, `c >= 0`.
    pub fn new(k: f64, c: f64) -> Result<Self> {
        Ok(Linear {
            k: positive("k", k)?,
            c: non_negative("c", c)?,
        })
    }
}

impl NormalLaw for Linear {
    #[inline(always)]
    fn force(&self, x: f64, xdot: f64) -> f64 {
        self.k * x + self.c * xdot
    }
    #[inline(always)]
    fn elastic_force(&self, x: f64) -> f64 {
        self.k * x
    }
    fn alpha(&self) -> f64 {
        1.0
    }
    fn beta(&self) -> f64 {
        0.0
    }
    fn stiffness(&self) -> f64 {
        self.k
    }
    fn damping(&self) -> f64 {
        self.c
    }
    fn with_damping(&self, c: f64) -> Self {
        Linear { c, ..*self }
    }
}
