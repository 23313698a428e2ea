//! Measurements of the sheared box and their statistics (DESIGN.md §1.5).
//!
//! # Stress (Babic et al. 1990; Campbell 2002)
//! ```text
//! P = (1/V) [ sum_p m_p u'_p u'_p  +  sum_contacts r_ij F_ij ]
//! ```
//! with `u'_p = v_p - gdot (y_p - Ly/2) x̂` the peculiar velocity (y in the
//! primary box, the same convention as the Lees–Edwards velocity jump),
//! `r_ij = r_i - r_j'` the branch vector to the minimum image `j'` and `F_ij`
//! the force on i from j. With repulsive contacts and this sign `P` is
//! positive in compression. Reported ([`Stress`]) in the paper's convention:
//! normal stresses `tau_ii = P_ii` (positive in compression) and shear
//! stresses `tau_ij = -P_ij` (i != j), so that `tau_xy > 0` for `gdot > 0`.
//! The dimensionless stress is `tau*_ij = tau_ij / (rho D^2 gdot^2)`.
//!
//! # Steady state: MSER-5 (White 1997; White, Cobb & Spratt 2000)
//! The series is cut into batches of 5 samples with means `Z_j`; the
//! truncation `d` (in batches, `d <= n_b / 2`) minimises
//! `MSER(d) = sum_{j >= d} (Z_j - mean_{>=d} Z)^2 / (n_b - d)^2`, the squared
//! standard error of the truncated mean; the transient ends at sample `5 d`.
//!
//! # Error bars: block averaging (Flyvbjerg & Petersen 1989)
//! Samples are correlated. The series is repeatedly halved by averaging
//! neighbours; at block size `B = 2^k` the standard error is
//! `SE_k = sqrt(var_k / (n_k - 1))`. The reported error is `SE_k` at the
//! smallest `B` with `B^3 > 2 n (SE_k / SE_0)^4` (Lee, Kent & Needs 2011,
//! PRB 84, 245117; the rule of `pyblock`), where the estimate has reached
//! its plateau; when no level qualifies the largest `SE_k` over levels with
//! at least 4 blocks is reported and `converged` is false.

/// A symmetric stress tensor (Pa), paper sign convention (module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Stress {
    /// Normal stress in the flow direction, positive in compression.
    pub xx: f64,
    /// Normal stress in the gradient direction, positive in compression.
    pub yy: f64,
    /// Normal stress in the neutral direction, positive in compression.
    pub zz: f64,
    /// Shear stress, positive for a positive shear rate.
    pub xy: f64,
    /// Shear stress xz (zero on average).
    pub xz: f64,
    /// Shear stress yz (zero on average).
    pub yz: f64,
}

impl Stress {
    /// From the compression-positive tensor `P` (row-major 3x3, Pa).
    pub fn from_pressure_tensor(p: &[[f64; 3]; 3]) -> Self {
        Stress {
            xx: p[0][0],
            yy: p[1][1],
            zz: p[2][2],
            xy: -0.5 * (p[0][1] + p[1][0]),
            xz: -0.5 * (p[0][2] + p[2][0]),
            yz: -0.5 * (p[1][2] + p[2][1]),
        }
    }

    /// Componentwise sum.
    pub fn plus(&self, o: &Stress) -> Stress {
        Stress {
            xx: self.xx + o.xx,
            yy: self.yy + o.yy,
            zz: self.zz + o.zz,
            xy: self.xy + o.xy,
            xz: self.xz + o.xz,
            yz: self.yz + o.yz,
        }
    }

    /// Componentwise product with a scalar.
    pub fn scaled(&self, s: f64) -> Stress {
        Stress {
            xx: self.xx * s,
            yy: self.yy * s,
            zz: self.zz * s,
            xy: self.xy * s,
            xz: self.xz * s,
            yz: self.yz * s,
        }
    }
}

/// One sample of the time series, taken at the end of a step. The kinetic
/// stress and fluctuation energy are instantaneous; the contact stress,
/// contact count, coordination and overlaps are averages over every step
/// since the previous sample (so no collision between samples is missed).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Sample {
    /// Step number.
    pub step: u64,
    /// Time (s).
    pub time: f64,
    /// Shear strain `gdot t`.
    pub strain: f64,
    /// Kinetic (streaming) stress (Pa).
    pub kinetic: Stress,
    /// Contact stress (Pa), averaged over every step since the previous sample.
    pub contact: Stress,
    /// Number of touching pairs, averaged over every step since the previous sample.
    pub contacts: f64,
    /// Coordination number `2 contacts / N` (interval average).
    pub coordination: f64,
    /// Mean overlap of touching pairs over the mean diameter D, over all
    /// contacts of all steps since the previous sample (0 without contacts).
    pub mean_overlap_over_d: f64,
    /// Largest overlap over D in the interval since the previous sample.
    pub max_overlap_over_d: f64,
    /// Fluctuation kinetic energy `sum m u'^2 / 2` (J).
    pub fluctuation_energy: f64,
    /// Contacts that ended since the previous sample (0 unless tracked).
    pub ended_contacts: u64,
    /// Summed duration (steps) of those contacts.
    pub ended_contact_steps: u64,
}

/// One real-valued column of the measured time series: its name (the
/// dataset name in `run.h5`, the key of Python's `Simulation.series()`) and
/// how to take it from a sample, given the stress scale
/// `k = 1 / (rho D^2 gdot^2)` that makes stresses dimensionless.
pub type SeriesColumn = (&'static str, fn(&Sample, f64) -> f64);

/// The real-valued columns of the time series, in output order (the step
/// number is the one integer column besides them).
pub const SERIES_COLUMNS: &[SeriesColumn] = &[
    ("time", |s, _| s.time),
    ("strain", |s, _| s.strain),
    ("tau_xx", |s, k| (s.kinetic.xx + s.contact.xx) * k),
    ("tau_yy", |s, k| (s.kinetic.yy + s.contact.yy) * k),
    ("tau_zz", |s, k| (s.kinetic.zz + s.contact.zz) * k),
    ("tau_xy", |s, k| (s.kinetic.xy + s.contact.xy) * k),
    ("tau_xx_kinetic", |s, k| s.kinetic.xx * k),
    ("tau_yy_kinetic", |s, k| s.kinetic.yy * k),
    ("tau_zz_kinetic", |s, k| s.kinetic.zz * k),
    ("tau_xy_kinetic", |s, k| s.kinetic.xy * k),
    ("tau_xx_contact", |s, k| s.contact.xx * k),
    ("tau_yy_contact", |s, k| s.contact.yy * k),
    ("tau_zz_contact", |s, k| s.contact.zz * k),
    ("tau_xy_contact", |s, k| s.contact.xy * k),
    ("contacts", |s, _| s.contacts),
    ("coordination", |s, _| s.coordination),
    ("mean_overlap_over_d", |s, _| s.mean_overlap_over_d),
    ("max_overlap_over_d", |s, _| s.max_overlap_over_d),
    ("fluctuation_energy", |s, _| s.fluctuation_energy),
];

/// A mean with its standard error.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct Estimate {
    /// Mean.
    pub mean: f64,
    /// Standard error of the mean (block averaging).
    pub std_err: f64,
}

/// Result of [`block_average`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockAverage {
    /// Mean of the series.
    pub mean: f64,
    /// Standard error at the chosen block size.
    pub std_err: f64,
    /// Chosen block size (samples).
    pub block_size: usize,
    /// True when the Lee–Kent–Needs plateau criterion was met.
    pub converged: bool,
}

/// Mean and standard error of a correlated series by Flyvbjerg–Petersen
/// blocking (module docs). An empty series gives NaN; one sample gives a
/// NaN error.
///
/// ```
/// use granflow_core::measure::block_average;
/// // Independent samples: the error is close to sigma / sqrt(n).
/// let mut rng = granflow_core::scene::Rng::new(3);
/// let x: Vec<f64> = (0..4096).map(|_| rng.normal()).collect();
/// let b = block_average(&x);
/// assert!((b.std_err - 1.0 / 64.0).abs() < 0.004, "{b:?}");
/// ```
pub fn block_average(series: &[f64]) -> BlockAverage {
    let n = series.len();
    if n == 0 {
        return BlockAverage {
            mean: f64::NAN,
            std_err: f64::NAN,
            block_size: 0,
            converged: false,
        };
    }
    let mean = series.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return BlockAverage {
            mean,
            std_err: f64::NAN,
            block_size: 1,
            converged: false,
        };
    }
    let mut x = series.to_vec();
    let mut levels: Vec<(usize, f64, usize)> = Vec::new(); // (block, se, n_k)
    let mut block = 1usize;
    while x.len() >= 2 {
        let nk = x.len();
        let m = x.iter().sum::<f64>() / nk as f64;
        let var = x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / nk as f64;
        levels.push((block, (var / (nk as f64 - 1.0)).sqrt(), nk));
        let half: Vec<f64> = x.chunks_exact(2).map(|c| 0.5 * (c[0] + c[1])).collect();
        x = half;
        block *= 2;
    }
    let se0 = levels[0].1;
    if se0 == 0.0 {
        return BlockAverage {
            mean,
            std_err: 0.0,
            block_size: 1,
            converged: true,
        };
    }
    for &(b, se, _) in &levels {
        let b3 = (b as f64).powi(3);
        if b3 > 2.0 * n as f64 * (se / se0).powi(4) {
            return BlockAverage {
                mean,
                std_err: se,
                block_size: b,
                converged: true,
            };
        }
    }
    let (b, se) = levels
        .iter()
        .filter(|l| l.2 >= 4)
        .map(|l| (l.0, l.1))
        .fold((1, se0), |acc, l| if l.1 > acc.1 { l } else { acc });
    BlockAverage {
        mean,
        std_err: se,
        block_size: b,
        converged: false,
    }
}

/// [`Estimate`] of a series by [`block_average`].
pub fn estimate(series: &[f64]) -> Estimate {
    let b = block_average(series);
    Estimate {
        mean: b.mean,
        std_err: b.std_err,
    }
}

/// Ratio of means `R = mean(a) / mean(b)` with the delta-method error: the
/// standard error of the linearised series `(a_k - R b_k) / mean(b)`, which
/// keeps the correlation of `a` and `b`.
pub fn ratio_estimate(a: &[f64], b: &[f64]) -> Estimate {
    let n = a.len().min(b.len());
    if n == 0 {
        return Estimate {
            mean: f64::NAN,
            std_err: f64::NAN,
        };
    }
    let ma = a[..n].iter().sum::<f64>() / n as f64;
    let mb = b[..n].iter().sum::<f64>() / n as f64;
    let r = ma / mb;
    let lin: Vec<f64> = (0..n).map(|k| (a[k] - r * b[k]) / mb).collect();
    Estimate {
        mean: r,
        std_err: block_average(&lin).std_err,
    }
}

/// MSER-5 truncation point (module docs): the index of the first steady
/// sample. Series shorter than 10 batches (50 samples) are not truncated.
///
/// ```
/// use granflow_core::measure::mser5;
/// // A decaying transient followed by noise-free steady values.
/// let x: Vec<f64> = (0..500).map(|k| if k < 100 { 10.0 - 0.1 * k as f64 } else { 0.0 }).collect();
/// let d = mser5(&x);
/// assert!((95..=105).contains(&d), "{d}");
/// ```
pub fn mser5(series: &[f64]) -> usize {
    let nb = series.len() / 5;
    if nb < 10 {
        return 0;
    }
    let z: Vec<f64> = series
        .chunks_exact(5)
        .map(|c| c.iter().sum::<f64>() / 5.0)
        .collect();
    // Suffix sums for O(n) evaluation.
    let mut s1 = vec![0.0; nb + 1];
    let mut s2 = vec![0.0; nb + 1];
    for j in (0..nb).rev() {
        s1[j] = s1[j + 1] + z[j];
        s2[j] = s2[j + 1] + z[j] * z[j];
    }
    let mut best = (0usize, f64::INFINITY);
    for d in 0..=nb / 2 {
        let m = (nb - d) as f64;
        let ss = (s2[d] - s1[d] * s1[d] / m).max(0.0);
        let v = ss / (m * m);
        if v < best.1 {
            best = (d, v);
        }
    }
    5 * best.0
}
