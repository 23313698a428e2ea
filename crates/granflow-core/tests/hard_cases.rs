//! Hard cases (docs/reliability.md): each must end with a correct result or
//! a clear error, never a silent blow-up.

use granflow_core::contact::{Hertz, Law, Linear};
use granflow_core::engine::{Simulation, SimulationSpec, TimeStep};
use granflow_core::Error;

fn spec(law: Law, box_d: f64, phi: f64, s: f64, strain: f64) -> SimulationSpec {
    let mut spec = SimulationSpec::paper(law);
    spec.box_size = [box_d; 3];
    spec.solid_fraction = phi;
    spec.shear_rate = s;
    spec.strain = strain;
    spec.sample_interval = 50;
    spec
}

fn linear() -> Law {
    Law::Linear(Linear::new(1.0e4, 0.52).unwrap())
}

fn finite_summary(sim: &Simulation) {
    let s = sim.summary();
    for e in [s.tau_xy, s.tau_yy, s.coordination, s.max_overlap_over_d] {
        assert!(e.mean.is_finite(), "{s:?}");
    }
}

#[test]
fn strong_damping_beta_half_e01_runs_dense() {
    // Hertz beta = 1/2 with the paper's e = 0.1 damping (C = 315.65).
    let law = Law::Hertz(Hertz::new(1.0e6, 315.65, 0.5).unwrap());
    let mut sim = Simulation::new(spec(law, 6.0, 0.6, 0.01, 1.0)).unwrap();
    sim.run().unwrap();
    finite_summary(&sim);
    let s = sim.summary();
    println!(
        "beta 1/2, e = 0.1, phi 0.6, S 0.01: tau_yy {:.3}, Z {:.3}",
        s.tau_yy.mean, s.coordination.mean
    );
    assert!(s.tau_yy.mean > 0.0);
}

#[test]
fn quasi_static_jammed_state_at_065_and_s_1e3() {
    let mut sim = Simulation::new(spec(linear(), 6.0, 0.65, 1e-3, 0.2)).unwrap();
    sim.run().unwrap();
    finite_summary(&sim);
    let s = sim.summary();
    println!(
        "phi 0.65, S 1e-3: Z {:.3}, max overlap/D {:.4}, tau_yy* {:.1}",
        s.coordination.mean, s.max_overlap_over_d.mean, s.tau_yy.mean
    );
    assert!(s.coordination.mean > 5.5, "jammed");
    assert!(s.max_overlap_over_d.mean < 0.1);
}

#[test]
fn long_elastic_run_keeps_energy() {
    // e = 1 (C = 0), no shear, 30 000 steps at the paper's dt: bounded drift.
    let mut sp = spec(
        Law::Linear(Linear::new(1.0e4, 0.0).unwrap()),
        6.0,
        0.5,
        0.0,
        0.0,
    );
    sp.sample_interval = 1000;
    let mut sim = Simulation::new(sp).unwrap();
    let mut rng = granflow_core::scene::Rng::new(3);
    let v: Vec<[f64; 3]> = (0..sim.n_particles())
        .map(|_| [0.3 * rng.normal(), 0.3 * rng.normal(), 0.3 * rng.normal()])
        .collect();
    sim.set_velocities(&v).unwrap();
    let e0 = sim.energy();
    let e0 = e0.kinetic + e0.elastic;
    let mut worst = 0.0f64;
    for _ in 0..30 {
        sim.step(1000).unwrap();
        let e = sim.energy();
        worst = worst.max(((e.kinetic + e.elastic) - e0).abs() / e0);
    }
    println!("e = 1, 30 000 steps: max relative energy error {worst:e}");
    assert!(worst < 1e-3, "{worst}");
}

#[test]
fn dt_at_the_edge_of_stability() {
    let base = spec(linear(), 6.0, 0.6, 0.01, 0.5);
    let limit = base.validate().unwrap().dt_stability_limit;
    // Just below the limit: accepted and runs without blowing up.
    let mut s = base.clone();
    s.dt = TimeStep::Seconds(0.99 * limit);
    let mut sim = Simulation::new(s).unwrap();
    sim.run().unwrap();
    finite_summary(&sim);
    // Just above: rejected before anything runs, naming dt.
    let mut s = base.clone();
    s.dt = TimeStep::Seconds(1.01 * limit);
    match s.validate().unwrap_err() {
        Error::InvalidParameter { name, .. } => assert_eq!(name, "dt"),
        e => panic!("{e}"),
    }
}

#[test]
fn fastest_densest_point_stops_with_a_diagnostic_or_runs_finite() {
    // phi = 0.65 at S = 10^-0.5: the softest state of the paper's grid
    // (h/D ~ S^2 tau*_yy is of order 1). Either it runs with finite results
    // or it stops with the overlap diagnostic; it must not produce NaN.
    for law in [
        linear(),
        Law::Hertz(Hertz::new(1.0e6, 5.80, 0.25).unwrap()),
        Law::Hertz(Hertz::new(1.0e6, 75.26, 0.5).unwrap()),
    ] {
        // One step is a strain of 0.01 here: sample every step, run to strain 3.
        let mut sp = spec(law, 6.0, 0.65, 10f64.powf(-0.5), 3.0);
        sp.sample_interval = 1;
        let mut sim = Simulation::new(sp).unwrap();
        match sim.run() {
            Ok(()) => {
                finite_summary(&sim);
                println!(
                    "{}: completed, max overlap/D {:.3}",
                    law.name(),
                    sim.summary().max_overlap_over_d.mean
                );
            }
            Err(Error::NoConvergence(msg)) => {
                println!("{}: {msg}", law.name());
                assert!(
                    msg.contains("overlap") || msg.contains("non-finite"),
                    "{msg}"
                );
                assert!(msg.contains("step"), "{msg}");
                assert!(msg.contains("smaller dt") || msg.contains("dt"), "{msg}");
            }
            Err(e) => panic!("{e}"),
        }
    }
}

#[test]
fn overlap_limit_is_a_setting_and_only_stops_runs() {
    // The linear law at phi = 0.65, S = 10^-0.5 (a point of the paper's
    // grid) exceeds the default limit of R/2; with the limit raised to R it
    // runs to the end, and the overlaps it reports stay below R.
    let base = || {
        let mut sp = spec(linear(), 8.0, 0.65, 10f64.powf(-0.5), 10.0);
        sp.sample_interval = 1;
        sp
    };
    let mut strict = Simulation::new(base()).unwrap();
    match strict.run() {
        Err(Error::NoConvergence(msg)) => {
            assert!(
                msg.contains("limit 0.5, run.max_overlap_over_radius"),
                "{msg}"
            );
        }
        r => panic!("expected the overlap diagnostic, got {r:?}"),
    }
    let failed_at = strict.steps();
    let mut sp = base();
    sp.max_overlap_over_radius = 1.0;
    let mut relaxed = Simulation::new(sp).unwrap();
    relaxed.run().unwrap();
    finite_summary(&relaxed);
    let s = relaxed.summary();
    println!(
        "strict limit stopped at step {failed_at}; limit 1: max overlap/D {:.3}",
        s.max_overlap_over_d.mean
    );
    assert!(s.max_overlap_over_d.mean < 0.5, "{s:?}");
    // Up to the failure the two runs are the same run.
    assert_eq!(
        strict.samples()[..10],
        relaxed.samples()[..10],
        "the limit must not change the dynamics"
    );
    // Out of range: named.
    let mut bad = base();
    bad.max_overlap_over_radius = 1.5;
    match bad.validate().unwrap_err() {
        Error::InvalidParameter { name, .. } => assert_eq!(name, "max_overlap_over_radius"),
        e => panic!("{e}"),
    }
}
