//! The sheared box against known physics: the kinetic theory of dilute,
//! rigid flow, and the qualitative findings of Ji & Shen (2006) at a few
//! points (small boxes to keep the suite fast; docs/validation.md has the
//! paper-size runs).

use granflow_core::contact::{Law, Linear};
use granflow_core::engine::{Simulation, SimulationSpec, Summary};

/// The paper's linear law (K = 1e4 N/m, C = 0.52: e = 0.6 for the mean pair).
fn run(box_d: f64, phi: f64, s: f64, strain: f64) -> Summary {
    let mut spec = SimulationSpec::paper(Law::Linear(Linear::new(1.0e4, 0.52).unwrap()));
    spec.box_size = [box_d; 3];
    spec.solid_fraction = phi;
    spec.shear_rate = s;
    spec.strain = strain;
    let run = spec.validate().unwrap();
    // One sample per 0.02 strain.
    spec.sample_interval = ((0.02 / (run.shear_rate_per_s * run.dt)).round() as u64).max(1);
    let mut sim = Simulation::new(spec).unwrap();
    sim.run().unwrap();
    sim.summary()
}

/// Lun, Savage, Jeffrey & Chepurniy (1984) for smooth spheres: (tau*_xy, tau*_yy).
fn lun_1984(nu: f64, e: f64) -> (f64, f64) {
    let pi = std::f64::consts::PI;
    let eta = 0.5 * (1.0 + e);
    let g0 = (2.0 - nu) / (2.0 * (1.0 - nu).powi(3));
    let f1 = nu * (1.0 + 4.0 * eta * nu * g0);
    let f2 = 5.0 * pi.sqrt() / 96.0
        * ((1.0 + 1.6 * eta * nu * g0) * (1.0 + 1.6 * eta * (3.0 * eta - 2.0) * nu * g0)
            / (eta * (2.0 - eta) * g0)
            + 768.0 / (25.0 * pi) * eta * nu * nu * g0);
    let f5 = 48.0 / pi.sqrt() * eta * (1.0 - eta) * nu * nu * g0;
    let t = f2 / f5;
    (f2 * t.sqrt(), f1 * t)
}

#[test]
fn lun_formulas_match_a_hand_computed_point() {
    // nu = 0.5, e = 0.6: g0 = 6, f1 = 5.3, f2 = 1.2803, f5 = 6.4977.
    let (xy, yy) = lun_1984(0.5, 0.6);
    assert!((xy - 0.5683).abs() < 1e-3, "{xy}");
    assert!((yy - 1.0443).abs() < 1e-3, "{yy}");
}

#[test]
fn dilute_rigid_flow_agrees_with_kinetic_theory() {
    // phi = 0.3, S = 0.01 (nearly rigid: mean overlap ~ 1e-3 D).
    let s = run(8.0, 0.3, 0.01, 20.0);
    let (xy, yy) = lun_1984(0.3, 0.6);
    let (rxy, ryy) = (s.tau_xy.mean / xy, s.tau_yy.mean / yy);
    println!("phi 0.3: tau_xy {} (LSJC {xy:.4}, ratio {rxy:.3}), tau_yy {} (LSJC {yy:.4}, ratio {ryy:.3})",
        s.tau_xy.mean, s.tau_yy.mean);
    assert!(
        (0.75..1.1).contains(&rxy),
        "tau_xy / kinetic theory = {rxy}"
    );
    assert!((0.7..1.1).contains(&ryy), "tau_yy / kinetic theory = {ryy}");
    assert!(s.mean_overlap_over_d.mean < 5e-3);
}

#[test]
fn dimensionless_stresses_are_flat_in_shear_rate_at_phi_04() {
    let slow = run(6.0, 0.4, 10f64.powf(-2.5), 10.0);
    let fast = run(6.0, 0.4, 10f64.powf(-1.5), 10.0);
    for (a, b, name) in [
        (slow.tau_xy, fast.tau_xy, "tau_xy"),
        (slow.tau_yy, fast.tau_yy, "tau_yy"),
    ] {
        let r = b.mean / a.mean;
        println!(
            "phi 0.4 {name}: {} at S = 10^-2.5, {} at 10^-1.5, ratio {r:.3}",
            a.mean, b.mean
        );
        // Statistical scatter of these short runs is ~5%; a rate-independent
        // real stress would give a ratio of 0.01.
        assert!(
            (0.8..1.2).contains(&r),
            "{name} changes by {r} over a decade of S"
        );
    }
}

#[test]
fn dense_stresses_fall_steeply_and_coordination_falls_with_shear_rate_at_065() {
    let slow = run(6.0, 0.65, 0.01, 4.0);
    let fast = run(6.0, 0.65, 0.1, 4.0);
    let slope = (fast.tau_yy.mean / slow.tau_yy.mean).log10();
    println!(
        "phi 0.65: tau_yy {} -> {} (slope {slope:.2}), Z {} -> {}",
        slow.tau_yy.mean, fast.tau_yy.mean, slow.coordination.mean, fast.coordination.mean
    );
    // A rate-independent real stress would give slope -2; the paper reports
    // "about -1"; dense flow falls at least that steeply.
    assert!(slope < -1.0, "slope {slope}");
    assert!(fast.coordination.mean < slow.coordination.mean - 0.3);
    assert!(
        slow.coordination.mean > 5.0,
        "jammed: Z = {}",
        slow.coordination.mean
    );
}

#[test]
fn coordination_rises_with_shear_rate_below_062() {
    let slow = run(6.0, 0.5, 0.01, 6.0);
    let fast = run(6.0, 0.5, 0.1, 6.0);
    println!(
        "phi 0.5: Z {} -> {}",
        slow.coordination.mean, fast.coordination.mean
    );
    assert!(fast.coordination.mean > 2.0 * slow.coordination.mean);
}
