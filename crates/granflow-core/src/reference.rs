//! Published restitution models the collision solver is checked against
//! (paper Eqs. 8 and 9, Fig. 2).

/// Coefficients `a_1..a_4` of the Ramirez et al. (1999) series (paper Eq. 8).
pub const RAMIREZ_COEFFICIENTS: [f64; 4] = [-1.0, 0.6, -0.315_119, 0.161_167];

/// Characteristic velocity `v*` (m/s) of the Ramirez et al. (1999) series for
/// the viscoelastic law `F = K x^1.5 + (3/2) A K sqrt(x) xdot` (paper Eq. 7):
/// `(v*)^(-1/5) = 1.15344 (3/2) A (K/m_eff)^(2/5)` (paper Eq. 8).
/// `a` in s, `k` in N/m^1.5, `m_eff` in kg. The series with this `v*` matches
/// the direct integration of Eq. 1 for `v << v*`
/// (`tests/collision.rs::ramirez_series_agrees_at_small_velocity`).
pub fn ramirez_v_star(a: f64, k: f64, m_eff: f64) -> f64 {
    let inv_fifth_root = 1.15344 * 1.5 * a * (k / m_eff).powf(0.4);
    inv_fifth_root.powi(-5)
}

/// Restitution from the Ramirez et al. (1999) series (paper Eq. 8),
/// `e = 1 + sum_k a_k (v/v*)^(k/5)`, truncated after `a_4`; valid for
/// `v << v*`. `v` and `v_star` in m/s.
///
/// ```
/// use granflow_core::reference::ramirez_series;
/// assert_eq!(ramirez_series(0.0, 1.0), 1.0);
/// let e = ramirez_series(1e-5, 1.0); // (v/v*)^(1/5) = 0.1
/// assert!((e - (1.0 - 0.1 + 0.6e-2 - 0.315119e-3 + 0.161167e-4)).abs() < 1e-15);
/// ```
pub fn ramirez_series(v: f64, v_star: f64) -> f64 {
    let s = (v / v_star).powf(0.2);
    let mut e = 1.0;
    let mut p = 1.0;
    for a in RAMIREZ_COEFFICIENTS {
        p *= s;
        e += a * p;
    }
    e
}

/// Bridges, Hatzes & Lin (1984) fit for ice, `e = 0.32 v^-0.234` with `v` in
/// **cm/s** (paper Eq. 9), capped at 1.
///
/// ```
/// let e = granflow_core::reference::bridges_ice(1.0);
/// assert!((e - 0.32).abs() < 1e-15);
/// ```
pub fn bridges_ice(v_cm_per_s: f64) -> f64 {
    (0.32 * v_cm_per_s.powf(-0.234)).min(1.0)
}
