//! Struct-of-arrays particle store of the bulk engine.
//!
//! One array per field, indexed by particle id (ids never change during a
//! run). Vectors are `[f64; 3]` so that one particle's position is one cache
//! line fetch in the pair loop; scalar fields are plain `Vec<f64>`.
//! Frictionless scenes carry no angular velocity, torque or orientation.

/// Positions, velocities, accelerations, radii and masses of N spheres (SI units).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Particles {
    /// Centre positions (m), kept inside the primary box `[0, L)^3`.
    pub position: Vec<[f64; 3]>,
    /// Velocities (m/s) in the laboratory frame (the mean shear flow included).
    pub velocity: Vec<[f64; 3]>,
    /// Accelerations `F / m` (m/s^2) from the last force evaluation.
    pub acceleration: Vec<[f64; 3]>,
    /// Radii (m).
    pub radius: Vec<f64>,
    /// Masses (kg).
    pub mass: Vec<f64>,
    /// Inverse masses `1 / m` (1/kg), cached for the kick.
    pub inv_mass: Vec<f64>,
}

impl Particles {
    /// Spheres of the given radii (m) and density (kg/m^3) at rest at the
    /// given positions; mass `m = rho (4/3) pi R^3`.
    pub fn new(position: Vec<[f64; 3]>, radius: Vec<f64>, density: f64) -> Self {
        let n = radius.len();
        let mass: Vec<f64> = radius
            .iter()
            .map(|&r| crate::contact::material::sphere_mass(2.0 * r, density))
            .collect();
        let inv_mass = mass.iter().map(|m| 1.0 / m).collect();
        Particles {
            position,
            velocity: vec![[0.0; 3]; n],
            acceleration: vec![[0.0; 3]; n],
            radius,
            mass,
            inv_mass,
        }
    }

    /// Number of particles.
    pub fn len(&self) -> usize {
        self.radius.len()
    }

    /// True when there are no particles.
    pub fn is_empty(&self) -> bool {
        self.radius.is_empty()
    }

    /// Total momentum `sum_p m_p v_p` (kg m/s).
    pub fn momentum(&self) -> [f64; 3] {
        let mut p = [0.0; 3];
        for (v, m) in self.velocity.iter().zip(&self.mass) {
            for k in 0..3 {
                p[k] += m * v[k];
            }
        }
        p
    }

    /// Total kinetic energy `sum_p m_p |v_p|^2 / 2` (J), laboratory frame.
    pub fn kinetic_energy(&self) -> f64 {
        self.velocity
            .iter()
            .zip(&self.mass)
            .map(|(v, m)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
            .sum()
    }

    /// Total solid volume `sum_p (4/3) pi R_p^3` (m^3).
    pub fn solid_volume(&self) -> f64 {
        self.radius
            .iter()
            .map(|r| 4.0 / 3.0 * std::f64::consts::PI * r * r * r)
            .sum()
    }
}
