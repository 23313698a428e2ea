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
//! # Error bars: fitted block averaging
//! Samples are correlated. The series is repeatedly halved by averaging
//! neighbours (Flyvbjerg & Petersen 1989); at block size `b = 2^k` with `m`
//! blocks the squared standard error is `SE_k^2 = var_k / (m - 1)`. Rather
//! than reading the error off a plateau of `SE_k` (which a series spanning
//! few correlation times never reaches: the plateau rule then reports a
//! third to a half of the true error), the whole curve is fitted to its
//! expectation for exponentially decaying correlations `r^k`,
//! `r = exp(-1/T)`:
//! `E[SE_k^2] = V (v(b) - v(b m)) / (m - 1)`, with `v(b)` the variance of
//! the mean of `b` samples over that of one ([`ar1_mean_variance`]), `T`
//! on a log grid and `V` by weighted least squares in log space (weights
//! `m - 1`). The error is `sqrt(V v(n))`. On AR(1) series with T = 100
//! samples and n = 1024 (10 correlation times) 15 % of the means fall
//! outside two error bars (200 series, `tests`), against 37 % with the
//! plateau rule of Lee, Kent & Needs (2011) used before (ideal: 5 %); with
//! T = 10, n = 256: 9 % against 15 %. An estimate is `reliable` when the series
//! spans [`MIN_CORRELATION_TIMES`] times `T`.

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
    /// Standard error of the mean (fitted block averaging).
    pub std_err: f64,
}

/// Result of [`block_average`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlockAverage {
    /// Mean of the series.
    pub mean: f64,
    /// Standard error of the mean from the fitted blocking curve.
    pub std_err: f64,
    /// Fitted correlation time `T` (samples) of the exponential model.
    pub correlation_time: f64,
    /// True when the series spans at least [`MIN_CORRELATION_TIMES`]
    /// correlation times, where the error bar can be trusted.
    pub reliable: bool,
}

/// Correlation times a series must span for its error bar to be trusted
/// (and for `run.target_relative_error` to stop a run).
pub const MIN_CORRELATION_TIMES: f64 = 50.0;

/// Candidate correlation times of the blocking fit, log-spaced from
/// [`FIT_T_MIN`] samples to [`FIT_T_MAX_OVER_N`] times the series length.
const FIT_POINTS: usize = 200;
const FIT_T_MIN: f64 = 0.1;
const FIT_T_MAX_OVER_N: f64 = 10.0;

/// Variance of the mean of `b` consecutive samples, over the variance of
/// one, for lag-k correlations `r^k` with `r = exp(-1/T)` (AR(1)):
/// `(1/b) [ (1 + r)/(1 - r) - 2 r (1 - r^b) / (b (1 - r)^2) ]`.
pub fn ar1_mean_variance(t: f64, b: f64) -> f64 {
    let q = -(-1.0 / t).exp_m1(); // 1 - r, accurate for large T
    let r = 1.0 - q;
    let one_minus_rb = -(-b / t).exp_m1();
    ((2.0 - q) / q - 2.0 * r * one_minus_rb / (b * q * q)) / b
}

/// Mean and standard error of a correlated series (module docs, "Error
/// bars"): Flyvbjerg–Petersen blocking, with the error taken from a fit of
/// the whole blocking curve to the exponential-correlation model rather
/// than from a plateau, which short series never reach. An empty series
/// gives NaN; fewer than 4 samples give the naive error, marked unreliable.
///
/// ```
/// use granflow_core::measure::block_average;
/// // Independent samples: the error is close to sigma / sqrt(n).
/// let mut rng = granflow_core::scene::Rng::new(3);
/// let x: Vec<f64> = (0..4096).map(|_| rng.normal()).collect();
/// let b = block_average(&x);
/// assert!((b.std_err - 1.0 / 64.0).abs() < 0.004, "{b:?}");
/// assert!(b.correlation_time < 1.0 && b.reliable);
/// ```
pub fn block_average(series: &[f64]) -> BlockAverage {
    let n = series.len();
    let mean = series.iter().sum::<f64>() / n as f64;
    let naive = |reliable| {
        let var = series.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
        BlockAverage {
            mean,
            std_err: (var / (n as f64 - 1.0)).sqrt(),
            correlation_time: f64::NAN,
            reliable,
        }
    };
    if n == 0 {
        return BlockAverage {
            mean: f64::NAN,
            std_err: f64::NAN,
            correlation_time: f64::NAN,
            reliable: false,
        };
    }
    if n < 4 {
        return naive(false);
    }
    // Blocking levels (block size b, squared error se2 = var/(m - 1), m blocks).
    let mut levels: Vec<(f64, f64, f64)> = Vec::new();
    let mut x = series.to_vec();
    let mut block = 1.0;
    while x.len() >= 4 {
        let m = x.len();
        let mu = x.iter().sum::<f64>() / m as f64;
        let var = x.iter().map(|v| (v - mu) * (v - mu)).sum::<f64>() / m as f64;
        levels.push((block, var / (m as f64 - 1.0), m as f64));
        x = x.chunks_exact(2).map(|c| 0.5 * (c[0] + c[1])).collect();
        block *= 2.0;
    }
    if levels[0].1 == 0.0 {
        return BlockAverage {
            mean,
            std_err: 0.0,
            correlation_time: 0.0,
            reliable: true,
        };
    }
    levels.retain(|l| l.1 > 0.0);
    // Expected se2 at level (b, m) for variance V and time T:
    // V (v(b) - v(b m)) / (m - 1), v = ar1_mean_variance (the sample mean
    // of the blocks absorbs part of their spread). Fit T on a log grid, V
    // in closed form, weights m - 1 (degrees of freedom), in log space.
    let nf = n as f64;
    let ratio = (FIT_T_MAX_OVER_N * nf / FIT_T_MIN).ln();
    let mut best = (f64::INFINITY, f64::NAN, f64::NAN);
    for k in 0..FIT_POINTS {
        let t = FIT_T_MIN * (ratio * k as f64 / (FIT_POINTS - 1) as f64).exp();
        let model: Vec<f64> = levels
            .iter()
            .map(|&(b, _, m)| (ar1_mean_variance(t, b) - ar1_mean_variance(t, b * m)) / (m - 1.0))
            .collect();
        if model.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            continue;
        }
        let (mut num, mut den) = (0.0, 0.0);
        for (&(_, se2, m), &g) in levels.iter().zip(&model) {
            num += (m - 1.0) * se2 * g;
            den += (m - 1.0) * g * g;
        }
        let v = num / den;
        let res: f64 = levels
            .iter()
            .zip(&model)
            .map(|(&(_, se2, m), &g)| (m - 1.0) * (se2.ln() - (v * g).ln()).powi(2))
            .sum();
        if res < best.0 {
            best = (res, t, v);
        }
    }
    let (_, t, v) = best;
    if !t.is_finite() {
        return naive(false);
    }
    BlockAverage {
        mean,
        std_err: (v * ar1_mean_variance(t, nf)).sqrt(),
        correlation_time: t,
        reliable: nf >= MIN_CORRELATION_TIMES * t,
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

/// Steady samples a window needs before a relative-error target may end a
/// run (block averaging needs enough blocks to be trusted).
pub const STOP_MIN_STEADY_SAMPLES: usize = 256;

/// The steady state of the stress series, as every summary defines it: the
/// window starts at the later MSER-5 truncation point of `tau_xy` and
/// `tau_yy`, and each is estimated by block averaging over it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyStress {
    /// Index of the first steady sample.
    pub start: usize,
    /// Samples in the steady window.
    pub samples: usize,
    /// Shear stress estimate.
    pub tau_xy: Estimate,
    /// Normal stress estimate.
    pub tau_yy: Estimate,
    /// The longer of the two fitted correlation times (samples).
    pub correlation_time: f64,
}

impl SteadyStress {
    /// The steady state of the series `xy` and `yy` (same length, same
    /// sampling; any common scale).
    pub fn of(xy: &[f64], yy: &[f64]) -> Self {
        let n = xy.len().min(yy.len());
        let (xy, yy) = (&xy[..n], &yy[..n]);
        let start = mser5(xy).max(mser5(yy));
        let (bx, by) = (block_average(&xy[start..]), block_average(&yy[start..]));
        let est = |b: BlockAverage| Estimate {
            mean: b.mean,
            std_err: b.std_err,
        };
        SteadyStress {
            start,
            samples: n - start,
            tau_xy: est(bx),
            tau_yy: est(by),
            correlation_time: bx.correlation_time.max(by.correlation_time),
        }
    }

    /// The stopping rule of `run.target_relative_error`: at least
    /// [`STOP_MIN_STEADY_SAMPLES`] steady samples spanning at least
    /// [`MIN_CORRELATION_TIMES`] correlation times, and relative standard
    /// errors of both stresses at most `target`.
    pub fn reached(&self, target: f64) -> bool {
        let rel = |e: &Estimate| (e.std_err / e.mean).abs();
        self.samples >= STOP_MIN_STEADY_SAMPLES
            && self.samples as f64 >= MIN_CORRELATION_TIMES * self.correlation_time
            && rel(&self.tau_xy) <= target
            && rel(&self.tau_yy) <= target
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Rng;

    /// An AR(1) series `x_k = rho x_{k-1} + e_k` (unit noise), after a
    /// burn-in, and its exact standard error of the mean (large n).
    fn ar1(rng: &mut Rng, rho: f64, n: usize) -> (Vec<f64>, f64) {
        let mut x = 0.0;
        for _ in 0..2000 {
            x = rho * x + rng.normal();
        }
        let v: Vec<f64> = (0..n)
            .map(|_| {
                x = rho * x + rng.normal();
                x
            })
            .collect();
        let var = 1.0 / (1.0 - rho * rho);
        let t = -1.0 / rho.ln();
        (v, (var * ar1_mean_variance(t, n as f64)).sqrt())
    }

    /// Fraction of means beyond two error bars and the median ratio of the
    /// error bar to the true error, over `trials` series.
    fn coverage(rho: f64, n: usize, trials: usize) -> (f64, f64) {
        let mut rng = Rng::new(11);
        let (mut outside, mut ratios) = (0usize, Vec::new());
        for _ in 0..trials {
            let (x, true_se) = ar1(&mut rng, rho, n);
            let b = block_average(&x);
            if b.mean.abs() > 2.0 * b.std_err {
                outside += 1;
            }
            ratios.push(b.std_err / true_se);
        }
        ratios.sort_by(f64::total_cmp);
        (outside as f64 / trials as f64, ratios[trials / 2])
    }

    #[test]
    fn mean_variance_of_ar1_has_its_limits() {
        // Independent samples: 1/b; b = 1: 1; T >> b: close to 1.
        assert!((ar1_mean_variance(1e-3, 10.0) - 0.1).abs() < 1e-12);
        assert!((ar1_mean_variance(50.0, 1.0) - 1.0).abs() < 1e-9);
        assert!((ar1_mean_variance(1e7, 8.0) - 1.0).abs() < 1e-5);
        // Long series: 2T / b (the integrated correlation time).
        let t: f64 = 20.0;
        let r = (-1.0 / t).exp();
        let b = 1e6;
        assert!((ar1_mean_variance(t, b) * b / ((1.0 + r) / (1.0 - r)) - 1.0).abs() < 1e-3);
    }

    #[test]
    fn error_bars_of_correlated_series_are_honest() {
        // T = 10 samples: nearly ideal from 25 correlation times on.
        let (out, ratio) = coverage(0.9, 256, 200);
        println!("rho 0.9, n 256: outside 2 SE {out:.3}, median SE/true {ratio:.2}");
        assert!(out < 0.12 && (0.8..1.2).contains(&ratio), "{out} {ratio}");
        let (out, ratio) = coverage(0.9, 4096, 100);
        println!("rho 0.9, n 4096: outside 2 SE {out:.3}, median SE/true {ratio:.2}");
        assert!(out < 0.08 && (0.9..1.1).contains(&ratio), "{out} {ratio}");
        // T = 100 samples, 10 correlation times: the plateau rule of
        // Flyvbjerg-Petersen / Lee et al. leaves 37 % outside; the fit ~18 %.
        let (out, ratio) = coverage(0.99, 1024, 200);
        println!("rho 0.99, n 1024: outside 2 SE {out:.3}, median SE/true {ratio:.2}");
        assert!(out < 0.25 && (0.7..1.3).contains(&ratio), "{out} {ratio}");
    }

    #[test]
    fn reliability_needs_fifty_correlation_times() {
        let mut rng = Rng::new(5);
        let (short, _) = ar1(&mut rng, 0.99, 1000);
        let b = block_average(&short);
        assert!(!b.reliable, "{b:?}");
        assert!((30.0..300.0).contains(&b.correlation_time), "{b:?}");
        let (long, _) = ar1(&mut rng, 0.9, 5000);
        let b = block_average(&long);
        assert!(
            b.reliable && (5.0..20.0).contains(&b.correlation_time),
            "{b:?}"
        );
    }

    #[test]
    fn degenerate_series_do_not_fail() {
        assert!(block_average(&[]).mean.is_nan());
        let b = block_average(&[1.0, 2.0]);
        assert!(!b.reliable && (b.std_err - 0.5).abs() < 1e-12, "{b:?}");
        let b = block_average(&[3.0; 100]);
        assert_eq!((b.mean, b.std_err, b.reliable), (3.0, 0.0, true));
    }
}
