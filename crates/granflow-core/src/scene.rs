//! Scene set-up: grain size distributions, a small deterministic PRNG, the
//! random packing generator and the initial shear velocities.
//!
//! # Packing (O'Hern et al. 2003, PRE 68, 011306, "point J" protocol)
//! Particles are placed uniformly at random in the periodic box at the
//! target solid fraction (overlaps allowed), and the soft harmonic energy
//! `E = sum_contacts x^2 / 2` is minimised with FIRE 2.0 (Bitzek et al. 2006,
//! PRL 97, 170201; Guénolé et al. 2020, Comput. Mater. Sci. 175, 109584),
//! with each particle's move per iteration capped at 0.05 D so that the
//! huge initial overlaps cannot blow the state up. Below jamming (random
//! close packing, about 0.64 for ±10 % sizes) the minimum has no overlap and
//! the minimisation stops once the largest overlap is below
//! [`PackingOptions::overlap_tolerance`]; above it (e.g. phi = 0.65) the
//! state is jammed, the energy stops decreasing, and the remaining overlaps
//! are reported ([`PackingReport`]). Everything is serial and deterministic
//! from the seed.

use crate::domain::LeesEdwards;
use crate::error::{positive, Error, Result};
use crate::neighbor::NeighborList;

/// xoshiro256** (Blackman & Vigna 2018) seeded through SplitMix64: small,
/// fast, and bit-reproducible everywhere.
///
/// ```
/// let mut a = granflow_core::scene::Rng::new(7);
/// let mut b = granflow_core::scene::Rng::new(7);
/// assert_eq!(a.next_u64(), b.next_u64());
/// let u = a.uniform();
/// assert!((0.0..1.0).contains(&u));
/// ```
#[derive(Debug, Clone)]
pub struct Rng {
    s: [u64; 4],
}

impl Rng {
    /// A generator whose state is four SplitMix64 outputs of `seed`.
    pub fn new(seed: u64) -> Self {
        let mut z = seed;
        let mut next = || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut x = z;
            x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            x ^ (x >> 31)
        };
        Rng {
            s: [next(), next(), next(), next()],
        }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let result = self.s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = self.s[1] << 17;
        self.s[2] ^= self.s[0];
        self.s[3] ^= self.s[1];
        self.s[1] ^= self.s[2];
        self.s[0] ^= self.s[3];
        self.s[2] ^= t;
        self.s[3] = self.s[3].rotate_left(45);
        result
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal deviate (Box–Muller, one of the pair).
    pub fn normal(&mut self) -> f64 {
        let u1 = 1.0 - self.uniform(); // (0, 1]
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    /// Uniform integer in `[0, n)`, `n > 0` (Lemire's multiply-shift; the
    /// bias is below 2^-40 for the sizes used here).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.next_u64() as u128 * n as u128) >> 64) as usize
    }
}

/// Distribution of grain diameters (m).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(tag = "distribution", rename_all = "snake_case")]
pub enum SizeDistribution {
    /// Diameters uniform in `[min, max]` (the paper: `[0.9 D, 1.1 D]`).
    Uniform {
        /// Smallest diameter (m).
        min: f64,
        /// Largest diameter (m).
        max: f64,
    },
    /// All grains of one diameter (m).
    Monodisperse {
        /// The diameter (m).
        diameter: f64,
    },
}

impl SizeDistribution {
    /// The paper's distribution: uniform in `[0.9 D, 1.1 D]`.
    pub fn paper(d: f64) -> Self {
        SizeDistribution::Uniform {
            min: 0.9 * d,
            max: 1.1 * d,
        }
    }

    /// Check the parameters (`0 < min <= max`, finite); errors name `diameter`.
    pub fn validate(&self) -> Result<()> {
        match *self {
            SizeDistribution::Uniform { min, max } => {
                positive("diameter", min)?;
                positive("diameter", max)?;
                if min > max {
                    return Err(Error::InvalidParameter {
                        name: "diameter",
                        value: format!("min {min} > max {max}"),
                        allowed: "min <= max",
                    });
                }
                Ok(())
            }
            SizeDistribution::Monodisperse { diameter } => {
                positive("diameter", diameter).map(|_| ())
            }
        }
    }

    /// Mean diameter D (m): `(min + max) / 2` for the uniform law.
    pub fn mean(&self) -> f64 {
        match *self {
            SizeDistribution::Uniform { min, max } => 0.5 * (min + max),
            SizeDistribution::Monodisperse { diameter } => diameter,
        }
    }

    /// Mean cube `E[D^3]` (m^3): `(max^4 - min^4) / (4 (max - min))` for the
    /// uniform law, so the mean grain volume is `(pi/6) E[D^3]`.
    ///
    /// ```
    /// use granflow_core::scene::SizeDistribution;
    /// let m3 = SizeDistribution::paper(1.0).mean_cube();
    /// assert!((m3 - 1.01).abs() < 1e-12); // D^3 + 3 D var, var = 0.2^2/12
    /// ```
    pub fn mean_cube(&self) -> f64 {
        match *self {
            SizeDistribution::Uniform { min, max } => {
                if max - min <= 1e-15 * max {
                    max * max * max
                } else {
                    (max.powi(4) - min.powi(4)) / (4.0 * (max - min))
                }
            }
            SizeDistribution::Monodisperse { diameter } => diameter.powi(3),
        }
    }

    /// Largest diameter (m).
    pub fn max(&self) -> f64 {
        match *self {
            SizeDistribution::Uniform { max, .. } => max,
            SizeDistribution::Monodisperse { diameter } => diameter,
        }
    }

    /// Smallest diameter (m).
    pub fn min(&self) -> f64 {
        match *self {
            SizeDistribution::Uniform { min, .. } => min,
            SizeDistribution::Monodisperse { diameter } => diameter,
        }
    }

    /// Quantile function `F^-1(u)` (m) for `u` in `[0, 1]`.
    pub fn quantile(&self, u: f64) -> f64 {
        match *self {
            SizeDistribution::Uniform { min, max } => min + (max - min) * u,
            SizeDistribution::Monodisperse { diameter } => diameter,
        }
    }

    /// `n` diameters (m) by stratified sampling, `D_k = F^-1((k + u_k)/n)`
    /// with `u_k` uniform in `[0, 1)`, in random order: random, but with the
    /// sample moments far closer to the distribution's than i.i.d. draws.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Vec<f64> {
        let mut d: Vec<f64> = (0..n)
            .map(|k| self.quantile((k as f64 + rng.uniform()) / n as f64))
            .collect();
        for k in (1..n).rev() {
            let j = rng.below(k + 1);
            d.swap(k, j);
        }
        d
    }
}

/// Settings of the packing generator.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PackingOptions {
    /// Stop when the largest overlap is below this fraction of D.
    pub overlap_tolerance: f64,
    /// Iteration budget of the minimisation.
    pub max_iterations: u64,
}

impl Default for PackingOptions {
    fn default() -> Self {
        PackingOptions {
            overlap_tolerance: 1e-5,
            max_iterations: 60_000,
        }
    }
}

/// What the packing generator reached.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct PackingReport {
    /// Number of particles.
    pub n_particles: usize,
    /// Solid fraction `sum (pi/6) D_p^3 / V`.
    pub solid_fraction: f64,
    /// Factor applied to all sampled diameters to hit the solid fraction exactly.
    pub diameter_scale: f64,
    /// FIRE iterations used.
    pub iterations: u64,
    /// True when the overlaps were relaxed below the tolerance (not jammed).
    pub relaxed: bool,
    /// Number of overlapping pairs left.
    pub contacts: usize,
    /// Mean overlap of the overlapping pairs over the mean diameter D.
    pub mean_overlap_over_d: f64,
    /// Largest overlap over D.
    pub max_overlap_over_d: f64,
}

/// Overlap statistics `(contacts, mean x/D, max x/D)` for positions and
/// radii in units of D.
fn overlap_forces(
    le: &LeesEdwards,
    nl: &NeighborList,
    pos: &[[f64; 3]],
    rad: &[f64],
    force: &mut [[f64; 3]],
) -> (usize, f64, f64, f64) {
    force.iter_mut().for_each(|f| *f = [0.0; 3]);
    let (mut n, mut sum, mut max, mut energy) = (0usize, 0.0, 0.0f64, 0.0);
    for &[i, j] in nl.pairs() {
        let (i, j) = (i as usize, j as usize);
        let (d, _) = le.separation(&pos[i], &pos[j]);
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let reach = rad[i] + rad[j];
        if r2 >= reach * reach {
            continue;
        }
        let dist = r2.sqrt();
        let x = reach - dist;
        let nv = if dist > 1e-12 {
            [d[0] / dist, d[1] / dist, d[2] / dist]
        } else {
            [1.0, 0.0, 0.0]
        };
        for k in 0..3 {
            force[i][k] += x * nv[k];
            force[j][k] -= x * nv[k];
        }
        n += 1;
        sum += x;
        max = max.max(x);
        energy += 0.5 * x * x;
    }
    let mean = if n > 0 { sum / n as f64 } else { 0.0 };
    (n, mean, max, energy)
}

/// A random homogeneous packing of spheres of diameters `diameters` (m) in
/// the periodic box `length` (m), see the module docs. `d_mean` (m) is the
/// unit D of the reported overlaps. Returns positions (m) inside the box.
pub fn random_packing(
    length: [f64; 3],
    diameters: &[f64],
    d_mean: f64,
    options: PackingOptions,
    rng: &mut Rng,
) -> Result<(Vec<[f64; 3]>, PackingReport)> {
    let n = diameters.len();
    let lu = [length[0] / d_mean, length[1] / d_mean, length[2] / d_mean];
    let le = LeesEdwards::new(lu, 0.0)?;
    let rad: Vec<f64> = diameters.iter().map(|d| 0.5 * d / d_mean).collect();
    let r_max = rad.iter().cloned().fold(0.0, f64::max);
    let l_min = lu.iter().cloned().fold(f64::INFINITY, f64::min);
    let skin = (0.3f64).min(0.5 * l_min - 2.0 * r_max);
    if skin <= 0.0 {
        return Err(Error::InvalidParameter {
            name: "box_size",
            value: format!("{lu:?} diameters"),
            allowed: "every side larger than two largest diameters",
        });
    }
    let mut pos: Vec<[f64; 3]> = (0..n)
        .map(|_| {
            [
                rng.uniform() * lu[0],
                rng.uniform() * lu[1],
                rng.uniform() * lu[2],
            ]
        })
        .collect();
    let mut nl = NeighborList::new(n, r_max, skin, &le, false)?;
    nl.rebuild(&le, &pos, &rad, 0);
    let mut vel = vec![[0.0f64; 3]; n];
    let mut force = vec![[0.0f64; 3]; n];
    let mut stats = overlap_forces(&le, &nl, &pos, &rad, &mut force);

    // FIRE 2.0 parameters (Guénolé et al. 2020, Table 1), unit masses and stiffness.
    let (dt_max, dt_min, f_inc, f_dec, alpha0, f_alpha, n_delay): (
        f64,
        f64,
        f64,
        f64,
        f64,
        f64,
        u32,
    ) = (0.2, 1e-4, 1.1, 0.5, 0.1, 0.99, 5);
    let max_move = 0.05;
    let (mut dt, mut alpha, mut n_pos) = (0.02f64, alpha0, 0u32);
    let mut iterations = 0u64;
    let mut relaxed = stats.2 < options.overlap_tolerance;
    let mut checkpoint_energy = stats.3;
    while !relaxed && iterations < options.max_iterations {
        iterations += 1;
        let p: f64 = vel
            .iter()
            .zip(&force)
            .map(|(v, f)| v[0] * f[0] + v[1] * f[1] + v[2] * f[2])
            .sum();
        if p > 0.0 {
            n_pos += 1;
            if n_pos > n_delay {
                dt = (dt * f_inc).min(dt_max);
                alpha *= f_alpha;
            }
        } else {
            n_pos = 0;
            dt = (dt * f_dec).max(dt_min);
            alpha = alpha0;
            for ((x, v), d) in pos.iter_mut().zip(&vel).zip(nl.disp.iter_mut()) {
                for k in 0..3 {
                    x[k] -= 0.5 * dt * v[k];
                    d[k] -= 0.5 * dt * v[k];
                }
                le.periodize(x, &mut [0.0; 3]);
            }
            vel.iter_mut().for_each(|v| *v = [0.0; 3]);
        }
        for (v, f) in vel.iter_mut().zip(&force) {
            for k in 0..3 {
                v[k] += dt * f[k];
            }
        }
        let vnorm = vel.iter().flatten().map(|v| v * v).sum::<f64>().sqrt();
        let fnorm = force.iter().flatten().map(|f| f * f).sum::<f64>().sqrt();
        if fnorm > 0.0 {
            let s = alpha * vnorm / fnorm;
            for (v, f) in vel.iter_mut().zip(&force) {
                for k in 0..3 {
                    v[k] = (1.0 - alpha) * v[k] + s * f[k];
                }
            }
        }
        let (mut max_d, mut max_step) = (0.0f64, 0.0f64);
        for i in 0..n {
            let mut dx = [dt * vel[i][0], dt * vel[i][1], dt * vel[i][2]];
            let len = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt();
            if len > max_move {
                let s = max_move / len;
                dx.iter_mut().for_each(|c| *c *= s);
            }
            max_step = max_step.max(len.min(max_move));
            let mut dummy = [0.0; 3];
            for k in 0..3 {
                pos[i][k] += dx[k];
                nl.disp[i][k] += dx[k];
            }
            le.periodize(&mut pos[i], &mut dummy);
            let d = nl.disp[i];
            max_d = max_d.max((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
        }
        nl.record_step(max_d, max_step);
        if nl.needs_rebuild(0.0, 0.0) {
            nl.rebuild(&le, &pos, &rad, 0);
        }
        stats = overlap_forces(&le, &nl, &pos, &rad, &mut force);
        relaxed = stats.2 < options.overlap_tolerance;
        if iterations % 2000 == 0 {
            // Jammed: the energy has stopped decreasing.
            if checkpoint_energy - stats.3 <= 1e-9 * checkpoint_energy {
                break;
            }
            checkpoint_energy = stats.3;
        }
    }
    if pos.iter().flatten().any(|c| !c.is_finite()) {
        return Err(Error::NoConvergence(
            "packing generator produced non-finite positions".into(),
        ));
    }
    let solid: f64 = diameters
        .iter()
        .map(|d| std::f64::consts::PI / 6.0 * d * d * d)
        .sum();
    let report = PackingReport {
        n_particles: n,
        solid_fraction: solid / (length[0] * length[1] * length[2]),
        diameter_scale: 1.0,
        iterations,
        relaxed,
        contacts: stats.0,
        mean_overlap_over_d: stats.1,
        max_overlap_over_d: stats.2,
    };
    let mut out: Vec<[f64; 3]> = pos
        .iter()
        .map(|p| [p[0] * d_mean, p[1] * d_mean, p[2] * d_mean])
        .collect();
    let real = LeesEdwards::new(length, 0.0)?;
    let mut dummy = [0.0; 3];
    for p in out.iter_mut() {
        real.periodize(p, &mut dummy);
    }
    Ok((out, report))
}

/// Initial velocities of simple shear (m/s): the mean profile
/// `u_x = gdot (y - Ly/2)` plus Gaussian fluctuations of standard deviation
/// `amplitude gdot D` in each component, shifted so that the fluctuations
/// carry zero total momentum (`sum_p m_p u'_p = 0`).
pub fn shear_velocities(
    domain: &LeesEdwards,
    pos: &[[f64; 3]],
    mass: &[f64],
    d_mean: f64,
    amplitude: f64,
    rng: &mut Rng,
) -> Vec<[f64; 3]> {
    let sigma = amplitude * domain.shear_rate() * d_mean;
    let mut fl: Vec<[f64; 3]> = pos
        .iter()
        .map(|_| {
            [
                sigma * rng.normal(),
                sigma * rng.normal(),
                sigma * rng.normal(),
            ]
        })
        .collect();
    let total_m: f64 = mass.iter().sum();
    let mut p = [0.0; 3];
    for (f, m) in fl.iter().zip(mass) {
        for k in 0..3 {
            p[k] += m * f[k];
        }
    }
    for f in fl.iter_mut() {
        for k in 0..3 {
            f[k] -= p[k] / total_m;
        }
    }
    fl.iter()
        .zip(pos)
        .map(|(f, r)| [domain.mean_velocity(r[1]) + f[0], f[1], f[2]])
        .collect()
}
