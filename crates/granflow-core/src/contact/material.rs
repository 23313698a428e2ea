//! Closed-form relations between material data, law parameters, restitution
//! and contact times (paper Eqs. 2–4, 7 and the Rayleigh time).

use std::f64::consts::PI;

/// Mass of a sphere of diameter `d` (m) and density `rho` (kg/m^3), in kg.
///
/// ```
/// let m = granflow_core::contact::material::sphere_mass(0.01, 1000.0);
/// assert!((m - 5.235987755982988e-4).abs() < 1e-18);
/// ```
pub fn sphere_mass(d: f64, rho: f64) -> f64 {
    rho * PI * d * d * d / 6.0
}

/// Effective (reduced) mass `m_i m_j / (m_i + m_j)` in kg; `M/2` for two equal
/// masses M. The paper's `C = zeta sqrt(2 M K)` (Eq. 2) is `2 zeta sqrt(m_eff K)`.
pub fn effective_mass(m_i: f64, m_j: f64) -> f64 {
    m_i * m_j / (m_i + m_j)
}

/// Hertz stiffness `K = (4/3) E* sqrt(R*)` in N/m^1.5 of two spheres of one
/// material, `E* = E / (2 (1 - nu^2))`, `R* = R_i R_j / (R_i + R_j)`.
/// For identical spheres of radius R this is paper Eq. 4,
/// `K = (sqrt 2 / 3) E sqrt(R) / (1 - nu^2)`.
///
/// `young` E in Pa, `poisson` nu, `r_eff` R* in m.
///
/// ```
/// use granflow_core::contact::material::hertz_stiffness;
/// let (e, nu, r): (f64, f64, f64) = (9.1e9, 0.28, 0.005);
/// let eq4 = 2f64.sqrt() / 3.0 * e * r.sqrt() / (1.0 - nu * nu);
/// assert!((hertz_stiffness(e, nu, r / 2.0) - eq4).abs() < 1e-6 * eq4);
/// ```
pub fn hertz_stiffness(young: f64, poisson: f64, r_eff: f64) -> f64 {
    let e_star = young / (2.0 * (1.0 - poisson * poisson));
    4.0 / 3.0 * e_star * r_eff.sqrt()
}

/// Damping coefficient of the beta = 1/2 viscoelastic law from the
/// dissipative time A (s): `C = (3/2) A K` (paper Eq. 7), in N s/m^1.5.
///
/// ```
/// let c = granflow_core::contact::material::damping_from_a(2.35e-5, 1.0e6);
/// assert!((c - 35.25).abs() < 1e-12);
/// ```
pub fn damping_from_a(a: f64, k: f64) -> f64 {
    1.5 * a * k
}

/// Rayleigh time `T_R = pi R / (0.16 nu + 0.88) sqrt(rho / G)` in s, with
/// `G = E / (2 (1 + nu))` (paper, section on time steps). `radius` in m,
/// `density` in kg/m^3, `young` in Pa.
///
/// ```
/// use granflow_core::contact::material::rayleigh_time;
/// let t = rayleigh_time(0.005, 920.0, 9.1e9, 0.28);
/// assert!((t - 8.641e-6).abs() < 0.001e-6, "{t}");
/// ```
pub fn rayleigh_time(radius: f64, density: f64, young: f64, poisson: f64) -> f64 {
    let shear_modulus = young / (2.0 * (1.0 + poisson));
    PI * radius / (0.16 * poisson + 0.88) * (density / shear_modulus).sqrt()
}

/// Damping ratio of the linear law for restitution `e`,
/// `zeta = -ln e / sqrt(pi^2 + ln^2 e)` (paper Eq. 3, Babic et al. 1990).
///
/// ```
/// let z = granflow_core::contact::material::linear_damping_ratio(0.6);
/// assert!((z - 0.16049).abs() < 1e-5);
/// ```
pub fn linear_damping_ratio(e: f64) -> f64 {
    let l = e.ln();
    -l / (PI * PI + l * l).sqrt()
}

/// Damping `C = 2 zeta sqrt(m_eff K)` (N s/m) of the linear law that gives
/// restitution `e` with the contact ending at zero overlap (paper Eqs. 2–3).
///
/// ```
/// use granflow_core::contact::material::{linear_damping, sphere_mass};
/// let m_eff = sphere_mass(0.01, 1000.0) / 2.0;
/// let c = linear_damping(0.6, m_eff, 1.0e4);
/// assert!((c - 0.52).abs() < 0.005); // Table 1
/// ```
pub fn linear_damping(e: f64, m_eff: f64, k: f64) -> f64 {
    2.0 * linear_damping_ratio(e) * (m_eff * k).sqrt()
}

/// Restitution `e = exp(-pi zeta / sqrt(1 - zeta^2))` of the linear law with
/// `zeta = C / (2 sqrt(m_eff K))`; 0 when overdamped (`zeta >= 1`).
pub fn linear_restitution(c: f64, m_eff: f64, k: f64) -> f64 {
    let zeta = c / (2.0 * (m_eff * k).sqrt());
    if zeta >= 1.0 {
        0.0
    } else {
        (-PI * zeta / (1.0 - zeta * zeta).sqrt()).exp()
    }
}

/// Contact time `t_c = pi / (omega_0 sqrt(1 - zeta^2))` (s) of the linear law,
/// `omega_0 = sqrt(K / m_eff)`; `None` when overdamped.
///
/// ```
/// use granflow_core::contact::material::{linear_contact_time, sphere_mass};
/// let m_eff = sphere_mass(0.01, 1000.0) / 2.0;
/// let tc = linear_contact_time(0.0, m_eff, 1.0e4).unwrap();
/// assert!((tc - 5.0830e-4).abs() < 1e-7);
/// ```
pub fn linear_contact_time(c: f64, m_eff: f64, k: f64) -> Option<f64> {
    let omega0 = (k / m_eff).sqrt();
    let zeta = c / (2.0 * (m_eff * k).sqrt());
    (zeta < 1.0).then(|| PI / (omega0 * (1.0 - zeta * zeta).sqrt()))
}

/// Maximum overlap of an undamped collision with `F = K x^alpha`:
/// `x_max = ((alpha + 1) m_eff v0^2 / (2 K))^(1/(alpha+1))` in m.
pub fn elastic_max_overlap(alpha: f64, k: f64, m_eff: f64, v0: f64) -> f64 {
    ((alpha + 1.0) * m_eff * v0 * v0 / (2.0 * k)).powf(1.0 / (alpha + 1.0))
}

/// Contact time of an undamped collision with `F = K x^alpha` (s):
/// `t_c = 2 (x_max / v0) sqrt(pi) Gamma(1 + 1/(alpha+1)) / Gamma(1/2 + 1/(alpha+1))`,
/// from `t_c = 2 ∫_0^x_max dx / sqrt(v0^2 - 2 K x^(alpha+1) / ((alpha+1) m_eff))`.
/// For alpha = 1 it is `pi sqrt(m_eff / K)`; for Hertz, `3.2181 (m_eff^2 / (K^2 v0))^(1/5)`.
///
/// ```
/// use granflow_core::contact::material::elastic_contact_time;
/// let t = elastic_contact_time(1.0, 1.0e4, 1.0, 0.6);
/// assert!((t - std::f64::consts::PI * 1e-2).abs() < 1e-14);
/// ```
pub fn elastic_contact_time(alpha: f64, k: f64, m_eff: f64, v0: f64) -> f64 {
    let p = 1.0 / (alpha + 1.0);
    let integral = PI.sqrt() * (ln_gamma(1.0 + p) - ln_gamma(0.5 + p)).exp();
    2.0 * elastic_max_overlap(alpha, k, m_eff, v0) / v0 * integral
}

/// `ln Gamma(x)` for `x > 0` (Lanczos approximation, g = 7, n = 9; relative
/// error below 1e-14 on the range used here).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Gamma(x) Gamma(1-x) = pi / sin(pi x).
        return (PI / (PI * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = COEF[0];
    let t = x + G + 0.5;
    for (i, c) in COEF.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ln_gamma_matches_known_values() {
        assert!((ln_gamma(1.0)).abs() < 1e-14);
        assert!((ln_gamma(0.5) - PI.sqrt().ln()).abs() < 1e-14);
        assert!((ln_gamma(5.0) - 24f64.ln()).abs() < 1e-13);
        assert!((ln_gamma(1.4) - 0.887_263_817_503_075_f64.ln()).abs() < 1e-13);
    }

    #[test]
    fn linear_restitution_inverts_linear_damping() {
        let m = 2.6e-4;
        for e in [0.999, 0.9, 0.6, 0.4, 0.1, 1e-3] {
            let c = linear_damping(e, m, 1e4);
            assert!((linear_restitution(c, m, 1e4) - e).abs() < 1e-14 * e.max(1e-3) * 10.0);
        }
    }

    #[test]
    fn hertz_elastic_contact_time_constant() {
        // t_c = 3.2181 (m^2 / (K^2 v0))^(1/5) for alpha = 3/2 (Johnson 1987: 2.87 (m^2/(R E*^2 v))^(1/5) with K = (4/3)E* sqrt R).
        let (k, m, v) = (1e6, 2.6e-4, 0.6);
        let t = elastic_contact_time(1.5, k, m, v);
        let c = t / (m * m / (k * k * v)).powf(0.2);
        assert!((c - 3.2181).abs() < 1e-4, "{c}");
    }
}
