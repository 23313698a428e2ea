//! # granflow-benches
//!
//! Shared scene definitions of the criterion benchmarks (`benches/`), the
//! `granflow-perf` driver binary (throughput runs, LAMMPS data export) and
//! the peer comparison script `peers/lammps_compare.py`. See
//! `docs/performance.md` for the results and how they were measured.

use granflow_core::contact::{Hertz, Law, Linear};
use granflow_core::engine::SimulationSpec;

/// The paper's three laws with restitution 0.6 for the mean pair (Table 1):
/// `linear` (K = 1e4 N/m, C = 0.52), `hertz-quarter` (K = 1e6, beta = 1/4,
/// C = 5.80) and `hertz-half` (K = 1e6, beta = 1/2, C = 75.26).
pub fn law(name: &str) -> Option<Law> {
    Some(match name {
        "linear" => Law::Linear(Linear::new(1.0e4, 0.52).ok()?),
        "hertz-quarter" => Law::Hertz(Hertz::new(1.0e6, 5.80, 0.25).ok()?),
        "hertz-half" => Law::Hertz(Hertz::new(1.0e6, 75.26, 0.5).ok()?),
        _ => return None,
    })
}

/// Names accepted by [`law`].
pub const LAWS: [&str; 3] = ["linear", "hertz-quarter", "hertz-half"];

/// The paper's scene (DESIGN.md §1.4) with `law`, solid fraction `phi`,
/// dimensionless shear rate `s` and a cubic box of `side` mean diameters
/// (10 for the paper; 10 x 10^(1/3) ~ 21.5 D holds ten times as many
/// particles at the same phi). Contact durations are not tracked (the
/// benchmarks time the bare engine; the driver can switch them on).
pub fn scene(law: Law, phi: f64, s: f64, side: f64) -> SimulationSpec {
    let mut spec = SimulationSpec::paper(law);
    spec.solid_fraction = phi;
    spec.shear_rate = s;
    spec.box_size = [side; 3];
    spec.track_contact_durations = false;
    // The paper's S = 10^-0.5 points reach overlaps above R/2 (as in the
    // sweep, configs/ji-shen-2006/sweep.toml).
    spec.max_overlap_over_radius = 1.0;
    spec
}

/// Box side (in mean diameters) holding about `n` particles at solid
/// fraction `phi` (mean grain volume of the paper's size distribution).
pub fn side_for(n: f64, phi: f64) -> f64 {
    // <d^3> of d uniform in [0.9, 1.1]: (1.1^4 - 0.9^4) / (4 * 0.2).
    let mean_cube = (1.1f64.powi(4) - 0.9f64.powi(4)) / 0.8;
    (n * std::f64::consts::PI / 6.0 * mean_cube / phi).cbrt()
}

/// Distribution-free confidence interval of a median from `n` independent
/// rounds: the order statistics `(x_(k), x_(n+1-k))` (1-based, sorted) with
/// the largest `k` whose coverage `1 - 2 P(Bin(n, 1/2) <= k - 1)` is at
/// least `level`, returned as `(k, coverage)`. With too few rounds for
/// `level` (n <= 5 at 95 %) it is `k = 1`, the whole range, with its lower
/// coverage. (Sign-test interval: e.g. Hollander & Wolfe, *Nonparametric
/// Statistical Methods*, ch. 3; n = 6: the range, 96.9 %; n = 10: the 2nd
/// and 9th values, 97.9 %.) Panics on `n = 0`.
pub fn median_interval_rank(n: usize, level: f64) -> (usize, f64) {
    assert!(n > 0, "no rounds");
    // P(Bin(n, 1/2) <= j) for j = 0, 1, ...: cumulative sums of C(n, j) / 2^n.
    let mut cdf = Vec::with_capacity(n.div_ceil(2));
    let (mut c, mut sum) = (0.5f64.powi(n as i32), 0.0);
    for j in 0..n.div_ceil(2) {
        sum += c;
        cdf.push(sum);
        c *= (n - j) as f64 / (j + 1) as f64;
    }
    let coverage = |k: usize| 1.0 - 2.0 * cdf[k - 1];
    let mut k = 1;
    while k < n.div_ceil(2) && coverage(k + 1) >= level {
        k += 1;
    }
    (k, coverage(k))
}

/// Median of `v` (not empty; any order).
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    if s.len() % 2 == 1 {
        s[m]
    } else {
        0.5 * (s[m - 1] + s[m])
    }
}

/// One rayon pool per entry of `threads`, with that many threads.
pub fn thread_pools(threads: &[usize]) -> Vec<rayon::ThreadPool> {
    threads
        .iter()
        .map(|&t| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .expect("a thread pool")
        })
        .collect()
}

/// The interval of [`median_interval_rank`] for the values `v` (any order):
/// `(low, high, coverage)`.
pub fn median_interval(v: &[f64], level: f64) -> (f64, f64, f64) {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let (k, c) = median_interval_rank(s.len(), level);
    (s[k - 1], s[s.len() - k], c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn side_for_gives_the_paper_box_and_count() {
        let side = side_for(1135.0, 0.6);
        assert!((side - 10.0).abs() < 0.01, "{side}");
        let run = scene(law("linear").unwrap(), 0.6, 0.01, 10.0)
            .validate()
            .unwrap();
        assert!(run.n_particles == 1135);
    }

    #[test]
    fn the_median_interval_has_the_sign_test_coverage() {
        // n = 6: only the range reaches 95 % (1 - 2/64).
        let (k, c) = median_interval_rank(6, 0.95);
        assert_eq!(k, 1);
        assert!((c - 62.0 / 64.0).abs() < 1e-15, "{c}");
        // n = 10: x_(2)..x_(9), 1 - 2 (1 + 10) / 1024.
        let (k, c) = median_interval_rank(10, 0.95);
        assert_eq!(k, 2);
        assert!((c - (1.0 - 22.0 / 1024.0)).abs() < 1e-15, "{c}");
        // n = 20: x_(6)..x_(15), coverage 0.9586 (table value).
        let (k, c) = median_interval_rank(20, 0.95);
        assert_eq!(k, 6);
        assert!((c - 0.958611).abs() < 1e-6, "{c}");
        // n = 5: too few for 95 %; the range, 1 - 2/32.
        assert_eq!(median_interval_rank(5, 0.95), (1, 1.0 - 2.0 / 32.0));
        // n = 1: a single value covers nothing.
        assert_eq!(median_interval_rank(1, 0.95), (1, 0.0));
        let (lo, hi, c) =
            median_interval(&[5.0, 1.0, 9.0, 3.0, 7.0, 2.0, 8.0, 4.0, 6.0, 10.0], 0.95);
        assert_eq!((lo, hi), (2.0, 9.0));
        assert!(c > 0.97);
    }
}
