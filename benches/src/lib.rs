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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_for_gives_the_paper_box_and_count() {
        let side = side_for(1135.0, 0.6);
        assert!((side - 10.0).abs() < 0.01, "{side}");
        let run = scene(law("linear").unwrap(), 0.6, 0.01, 10.0)
            .validate()
            .unwrap();
        assert!(run.n_particles == 1135);
    }
}
