//! Physics tests of the sheared-box engine. Each checks an invariant or a
//! qualitative result that a wrong engine would fail.
//!
//! The throughput benchmark of the paper's scene is `#[ignore]`d; run it with
//! `cargo test -p granflow-core --release --test engine -- --ignored --nocapture`.

use granflow_core::contact::{Hertz, Law, Linear, Tension};
use granflow_core::engine::{Simulation, SimulationSpec, TimeStep};
use granflow_core::Error;

fn linear(c: f64) -> Law {
    Law::Linear(Linear::new(1.0e4, c).unwrap())
}

/// A small scene: box `n` D, phi, S, the paper's linear law with damping `c`.
fn small(n: f64, phi: f64, s: f64, c: f64) -> SimulationSpec {
    let mut spec = SimulationSpec::paper(linear(c));
    spec.box_size = [n; 3];
    spec.solid_fraction = phi;
    spec.shear_rate = s;
    spec.sample_interval = 20;
    // Several threads take the parallel path even in these small boxes.
    spec.parallel_min_particles = 0;
    spec
}

/// Random velocities of rms `v` per component (deterministic).
fn thermal(sim: &Simulation, v: f64, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = granflow_core::scene::Rng::new(seed);
    (0..sim.n_particles())
        .map(|_| [v * rng.normal(), v * rng.normal(), v * rng.normal()])
        .collect()
}

/// Thermal motion without shear in `spec` for `steps` steps: the largest
/// change of a momentum component over the summed `m |v|`, and the contacts
/// at the end.
fn momentum_drift(spec: SimulationSpec, steps: u64) -> (f64, usize) {
    let mut sim = Simulation::new(spec).unwrap();
    let v = thermal(&sim, 0.3, 11);
    sim.set_velocities(&v).unwrap();
    let p0 = sim.momentum();
    let scale: f64 = sim
        .velocities()
        .iter()
        .zip(sim.masses())
        .map(|(v, m)| m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt())
        .sum();
    sim.step(steps).unwrap();
    let p1 = sim.momentum();
    let err = (0..3).map(|k| (p1[k] - p0[k]).abs()).fold(0.0, f64::max) / scale;
    println!(
        "momentum: relative error {err:e} after {steps} steps of {} grains, {} contacts",
        sim.n_particles(),
        sim.contacts().len()
    );
    (err, sim.contacts().len())
}

#[test]
fn momentum_is_conserved_to_round_off_without_shear() {
    let (err, contacts) = momentum_drift(small(6.0, 0.5, 0.0, 0.52), 3000);
    assert!(err < 1e-13, "momentum drift {err:e}");
    // The run did collide.
    assert!(contacts > 10);
}

/// Max relative energy error over a run of `steps` with e = 1 and dt = t_c / `fraction`.
fn energy_error(fraction: f64, steps: u64) -> f64 {
    let mut spec = small(6.0, 0.5, 0.0, 0.0);
    spec.dt = TimeStep::LinearContactFraction {
        fraction,
        restitution: None,
    };
    let mut sim = Simulation::new(spec).unwrap();
    let v = thermal(&sim, 0.3, 5);
    sim.set_velocities(&v).unwrap();
    let e0 = sim.energy();
    let e0 = e0.kinetic + e0.elastic;
    let mut worst = 0.0f64;
    let chunk = (steps / 200).max(1);
    let mut done = 0;
    while done < steps {
        sim.step(chunk).unwrap();
        done += chunk;
        let e = sim.energy();
        worst = worst.max(((e.kinetic + e.elastic) - e0).abs() / e0);
    }
    worst
}

#[test]
fn energy_is_conserved_without_damping_and_the_error_is_second_order() {
    // Same physical time (about 60 contact times) at two step sizes.
    let e50 = energy_error(50.0, 3000);
    let e100 = energy_error(100.0, 6000);
    println!(
        "energy: max relative error {e50:e} (t_c/50), {e100:e} (t_c/100), ratio {}",
        e50 / e100
    );
    // Measured 1.6e-4 (max over the run, 60 contact times, e = 1).
    assert!(e50 < 5e-4, "energy error {e50:e} at dt = t_c/50");
    // Velocity Verlet is second order: halving dt divides the error by ~4.
    assert!(e50 / e100 > 2.5, "error ratio {}", e50 / e100);
}

#[test]
fn lees_edwards_shift_leaves_forces_and_peculiar_velocities_unchanged() {
    let mut sim = Simulation::new(small(6.0, 0.6, 0.1, 0.52)).unwrap();
    sim.step(700).unwrap(); // nonzero offset
    let offset = sim.domain().offset();
    assert!(offset > 0.0);
    let ly = sim.domain().length()[1];
    let key = |s: &Simulation| {
        let mut c: Vec<_> = s
            .contacts()
            .into_iter()
            .map(|c| ((c.i, c.j), c.overlap, c.force))
            .collect();
        c.sort_by_key(|a| a.0);
        c
    };
    let peculiar = |s: &Simulation| -> Vec<[f64; 3]> {
        let d = s.domain();
        s.positions()
            .iter()
            .zip(s.velocities())
            .map(|(r, v)| d.peculiar_velocity(r, v))
            .collect()
    };
    let before = key(&sim);
    let u_before = peculiar(&sim);
    let y_before: Vec<f64> = sim.positions().iter().map(|r| r[1]).collect();
    // Force evaluation uses the current velocities: compare against a
    // refresh without translation.
    sim.translate([0.0; 3]).unwrap();
    let before = {
        let b = key(&sim);
        assert_eq!(b.len(), before.len());
        b
    };
    let dy = 0.37 * ly;
    sim.translate([0.0, dy, 0.0]).unwrap();
    let after = key(&sim);
    assert_eq!(before.len(), after.len());
    assert!(!before.is_empty());
    let crossed = y_before.iter().filter(|&&y| y + dy >= ly).count();
    assert!(crossed > 10, "{crossed}");
    let mut worst = 0.0f64;
    for (a, b) in before.iter().zip(&after) {
        assert_eq!(a.0, b.0);
        let scale = a.2.iter().map(|f| f.abs()).fold(0.0, f64::max).max(1e-12);
        for k in 0..3 {
            worst = worst.max((a.2[k] - b.2[k]).abs() / scale);
        }
    }
    println!(
        "LE shift: {} contacts, {crossed} particles crossed, max relative force change {worst:e}",
        before.len()
    );
    assert!(worst < 1e-6, "{worst:e}");
    // Peculiar velocities: a crossing changes v_x by gdot Ly but not u'.
    // Shifting everything up by dy changes every u'_x by -gdot dy (the mean
    // profile is evaluated higher up), crossing or not: a crossing particle's
    // v_x drops by gdot Ly and its u' is continuous.
    let gdot = sim.parameters().shear_rate_per_s;
    let u_after = peculiar(&sim);
    for (a, b) in u_before.iter().zip(&u_after) {
        assert!((a[0] - gdot * dy - b[0]).abs() < 1e-9, "{a:?} {b:?}");
        assert!((a[1] - b[1]).abs() < 1e-15 && (a[2] - b[2]).abs() < 1e-15);
    }
}

#[test]
fn simple_shear_profile_is_linear_with_positive_stresses() {
    let mut spec = small(6.0, 0.5, 0.1, 0.52);
    spec.strain = 12.0;
    let mut sim = Simulation::new(spec).unwrap();
    let gdot = sim.parameters().shear_rate_per_s;
    let ly = sim.domain().length()[1];
    let nbins = 6;
    let mut sum = vec![0.0; nbins];
    let mut cnt = vec![0.0; nbins];
    // Transient, then accumulate the profile every 10 steps.
    sim.run_to_strain(3.0, |_| std::ops::ControlFlow::Continue(()))
        .unwrap();
    let steps = (9.0 / (gdot * sim.parameters().dt)) as u64;
    for _ in 0..steps / 10 {
        sim.step(10).unwrap();
        for (r, v) in sim.positions().iter().zip(sim.velocities()) {
            let b = ((r[1] / ly * nbins as f64) as usize).min(nbins - 1);
            sum[b] += v[0];
            cnt[b] += 1.0;
        }
    }
    // Least-squares slope of the bin means against the bin centres.
    let ys: Vec<f64> = (0..nbins)
        .map(|b| (b as f64 + 0.5) * ly / nbins as f64)
        .collect();
    let us: Vec<f64> = (0..nbins).map(|b| sum[b] / cnt[b]).collect();
    let my = ys.iter().sum::<f64>() / nbins as f64;
    let mu = us.iter().sum::<f64>() / nbins as f64;
    let sxy: f64 = ys.iter().zip(&us).map(|(y, u)| (y - my) * (u - mu)).sum();
    let sxx: f64 = ys.iter().map(|y| (y - my) * (y - my)).sum();
    let slope = sxy / sxx;
    let resid = ys
        .iter()
        .zip(&us)
        .map(|(y, u)| (u - (mu + slope * (y - my))).abs())
        .fold(0.0, f64::max);
    let s = sim.summary();
    println!(
        "shear profile: slope/gdot = {:.4}, max residual {:.3} gdot D, tau_xy* = {:.3} ± {:.3}, tau_yy* = {:.3} ± {:.3}, steady from strain {:.2}",
        slope / gdot,
        resid / (gdot * sim.parameters().mean_diameter),
        s.tau_xy.mean,
        s.tau_xy.std_err,
        s.tau_yy.mean,
        s.tau_yy.std_err,
        s.steady_start_strain
    );
    assert!((slope / gdot - 1.0).abs() < 0.05, "slope {}", slope / gdot);
    assert!(resid < 0.3 * gdot * sim.parameters().mean_diameter);
    assert!(s.tau_xy.mean > 3.0 * s.tau_xy.std_err && s.tau_xy.mean > 0.0);
    assert!(s.tau_yy.mean > 3.0 * s.tau_yy.std_err && s.tau_yy.mean > 0.0);
    assert!(s.tau_xx.mean > 0.0 && s.tau_zz.mean > 0.0);
    assert!(s.bulk_friction.mean > 0.0 && s.bulk_friction.mean < 1.0);
    assert!(s.coordination.mean > 0.0);
    let d = s.contact_duration_over_tc.unwrap();
    assert!(d.mean > 0.5 && d.mean < 20.0, "{d:?}");
}

#[test]
fn kinetic_stress_dominates_dilute_flow_and_contact_stress_dense_flow() {
    let mut dilute = small(8.0, 0.1, 0.1, 0.52);
    dilute.strain = 20.0;
    let mut sim = Simulation::new(dilute).unwrap();
    sim.run().unwrap();
    let d = sim.summary();
    let mut dense = small(6.0, 0.6, 0.1, 0.52);
    dense.strain = 6.0;
    let mut sim = Simulation::new(dense).unwrap();
    sim.run().unwrap();
    let c = sim.summary();
    println!(
        "phi 0.1: tau_yy kinetic {:.3} contact {:.3}; phi 0.6: kinetic {:.3} contact {:.3}",
        d.tau_yy_kinetic.mean, d.tau_yy_contact.mean, c.tau_yy_kinetic.mean, c.tau_yy_contact.mean
    );
    assert!(d.tau_yy_kinetic.mean > 1.5 * d.tau_yy_contact.mean);
    assert!(d.tau_xy_kinetic.mean > d.tau_xy_contact.mean);
    assert!(c.tau_yy_contact.mean > 3.0 * c.tau_yy_kinetic.mean);
    assert!(c.tau_xy_contact.mean > 3.0 * c.tau_xy_kinetic.mean);
}

fn bits(s: &granflow_core::engine::Summary) -> Vec<u64> {
    let mut v = Vec::new();
    for e in [
        s.tau_xx,
        s.tau_xx_kinetic,
        s.tau_xx_contact,
        s.tau_yy,
        s.tau_yy_kinetic,
        s.tau_yy_contact,
        s.tau_zz,
        s.tau_xy,
        s.tau_xy_kinetic,
        s.tau_xy_contact,
        s.coordination,
        s.inertial_number,
        s.bulk_friction,
        s.mean_overlap_over_d,
        s.max_overlap_over_d,
        s.contact_duration_s.unwrap(),
    ] {
        v.push(e.mean.to_bits());
        v.push(e.std_err.to_bits());
    }
    v.push(s.neighbor_rebuilds);
    v.push(s.completed_contacts);
    v
}

/// Positions and velocities, bit for bit.
fn state_bits(sim: &Simulation) -> Vec<u64> {
    sim.positions()
        .iter()
        .chain(sim.velocities())
        .flatten()
        .map(|x| x.to_bits())
        .collect()
}

/// Summary and state bits of a short sheared run on `threads` threads, in
/// force blocks of `block` particles.
fn run_in_pool(threads: usize, block: usize) -> (Vec<u64>, Vec<u64>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut spec = small(8.0, 0.55, 0.1, 0.52);
        spec.strain = 1.5;
        spec.force_block_particles = block;
        let mut sim = Simulation::new(spec).unwrap();
        sim.run().unwrap();
        (bits(&sim.summary()), state_bits(&sim))
    })
}

#[test]
fn same_bits_for_one_to_four_threads_and_repeated_runs() {
    // One force block (the whole box), then blocks of 128 particles: 5
    // blocks, so pairs reach into the next block and, across the
    // Lees-Edwards and periodic images, into later ones (halo entries);
    // on two to four threads (one range each) direct pairs cross the
    // ranges' ends (the incoming passes).
    for block in [granflow_core::engine::FORCE_BLOCK_PARTICLES, 128] {
        let (s1, x1) = run_in_pool(1, block);
        let (s2, x2) = run_in_pool(2, block);
        let (s3, x3) = run_in_pool(2, block);
        // Three threads: three ranges, one shorter than a block.
        let (s4, x4) = run_in_pool(3, block);
        // Four: the ranges halved twice on the pool.
        let (s5, x5) = run_in_pool(4, block);
        assert_eq!(s1, s2, "block {block}");
        assert_eq!(x1, x2, "block {block}");
        assert_eq!(s2, s3, "block {block}");
        assert_eq!(x2, x3, "block {block}");
        assert_eq!(s1, s4, "block {block}");
        assert_eq!(x1, x4, "block {block}");
        assert_eq!(s1, s5, "block {block}");
        assert_eq!(x1, x5, "block {block}");
    }
}

#[test]
fn force_blocks_change_only_the_rounding() {
    // The same sheared run in one block and in blocks of 128 particles: the
    // forces are the same sums in another order, so the states agree to
    // round-off over a short run (before chaos amplifies the last bits).
    let run = |block: usize| {
        let mut spec = small(8.0, 0.6, 0.1, 0.52);
        spec.force_block_particles = block;
        let mut sim = Simulation::new(spec).unwrap();
        sim.step(50).unwrap();
        sim
    };
    let (one, blocked) = (run(1 << 20), run(128));
    assert!(
        one.n_particles() > 4 * 128,
        "{} particles",
        one.n_particles()
    );
    let d = one.parameters().mean_diameter;
    let worst = one
        .positions()
        .iter()
        .zip(blocked.positions())
        .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
        .fold(0.0, f64::max)
        / d;
    println!("largest position difference after 50 steps: {worst:e} D");
    assert!(worst > 0.0, "the summation order differs, so some bits do");
    assert!(worst < 1e-10, "{worst:e} D");
}

#[test]
fn momentum_is_conserved_to_round_off_in_force_blocks() {
    // Every pair force reaches both grains, also across force blocks and
    // through the halo entries (blocks of 128: at least 5 blocks here).
    let mut spec = small(9.0, 0.5, 0.0, 0.52);
    spec.force_block_particles = 128;
    assert!(spec.validate().unwrap().n_particles > 4 * 128);
    let (err, contacts) = momentum_drift(spec, 2000);
    assert!(err < 1e-13, "momentum drift {err:e}");
    assert!(contacts > 10);
}

#[test]
fn jammed_packing_at_065_is_reached_and_runs_without_blow_up() {
    let mut spec = small(6.0, 0.65, 0.01, 0.52);
    spec.sample_interval = 50;
    let mut sim = Simulation::new(spec).unwrap();
    let p = *sim.packing();
    println!("phi 0.65 packing: {p:?}");
    assert!((p.solid_fraction - 0.65).abs() < 1e-12);
    assert!(!p.relaxed, "0.65 is above random close packing");
    assert!(p.max_overlap_over_d < 0.05 && p.mean_overlap_over_d > 0.0);
    sim.step(3000).unwrap();
    let last = sim.samples().last().unwrap();
    println!(
        "after 3000 steps: coordination {:.2}, max overlap/D {:.4}",
        last.coordination, last.max_overlap_over_d
    );
    assert!(last.coordination > 4.0);
    // Sheared jammed states carry overlaps of a few per cent of D; a blow-up
    // would stop the run at half a radius (0.25 D).
    assert!(last.max_overlap_over_d < 0.15);
}

#[test]
fn dilute_packing_relaxes_all_overlaps() {
    let mut sim = Simulation::new(small(6.0, 0.3, 0.1, 0.52)).unwrap();
    let p = *sim.packing();
    assert!(p.relaxed && p.max_overlap_over_d < 1e-5, "{p:?}");
    sim.step(10).unwrap();
}

fn field(e: Error) -> &'static str {
    match e {
        Error::InvalidParameter { name, .. } => name,
        other => panic!("expected InvalidParameter, got {other}"),
    }
}

#[test]
fn bad_spec_fields_are_named() {
    let base = small(6.0, 0.5, 0.1, 0.52);
    let mut s = base.clone();
    s.solid_fraction = 0.8;
    assert_eq!(field(s.validate().unwrap_err()), "solid_fraction");
    s.solid_fraction = 0.0;
    assert_eq!(field(s.validate().unwrap_err()), "solid_fraction");
    let mut s = base.clone();
    s.dt = TimeStep::LinearContactFraction {
        fraction: 2.0,
        restitution: None,
    };
    assert_eq!(field(s.validate().unwrap_err()), "dt");
    let mut s = base.clone();
    s.dt = TimeStep::Seconds(-1.0);
    assert_eq!(field(s.validate().unwrap_err()), "dt");
    let mut s = base.clone();
    s.shear_rate = f64::NAN;
    assert_eq!(field(s.validate().unwrap_err()), "shear_rate");
    let mut s = base.clone();
    s.box_size = [2.0, 6.0, 6.0];
    assert_eq!(field(s.validate().unwrap_err()), "box_size");
    let mut s = base.clone();
    s.density = 0.0;
    assert_eq!(field(s.validate().unwrap_err()), "density");
    let mut s = base.clone();
    s.sample_interval = 0;
    assert_eq!(field(s.validate().unwrap_err()), "sample_interval");
    for block in [0, 100] {
        let mut s = base.clone();
        s.force_block_particles = block;
        assert_eq!(field(s.validate().unwrap_err()), "force_block_particles");
    }
    let mut s = base.clone();
    s.diameter = granflow_core::scene::SizeDistribution::Uniform {
        min: 0.011,
        max: 0.009,
    };
    assert_eq!(field(s.validate().unwrap_err()), "diameter");
    let msg = Simulation::new({
        let mut s = base.clone();
        s.solid_fraction = 0.9;
        s
    })
    .unwrap_err()
    .to_string();
    assert!(msg.contains("`solid_fraction`"), "{msg}");
    // A Hertz law with the paper's dt passes; a huge dt is rejected.
    let mut s = base.clone();
    s.law = Law::Hertz(Hertz::new(1.0e6, 5.80, 0.25).unwrap());
    let p = s.validate().unwrap();
    assert!((p.dt * 50.0 / p.contact_time_linear - 1.0).abs() < 1e-12);
    s.dt = TimeStep::Seconds(10.0 * p.dt);
    assert_eq!(field(s.validate().unwrap_err()), "dt");
}

#[test]
fn overlap_blow_up_is_an_error_naming_step_and_particles() {
    // Far too soft for this shear rate: the grains interpenetrate.
    let mut spec = small(6.0, 0.6, 0.3, 0.0);
    spec.law = Law::Linear(Linear::new(10.0, 0.0).unwrap());
    spec.dt = TimeStep::Seconds(1e-5);
    spec.shear_rate = 0.3;
    let mut sim = Simulation::new(spec).unwrap();
    let err = sim.run_to_strain(20.0, |_| std::ops::ControlFlow::Continue(()));
    let msg = err.unwrap_err().to_string();
    println!("{msg}");
    assert!(msg.contains("step") && msg.contains("particles") && msg.contains("smaller dt"));
}

#[test]
fn clamped_tension_never_pulls_and_allowed_tension_does() {
    let count_pulling = |tension: Tension| {
        let mut spec = small(6.0, 0.55, 0.1, 1.91);
        spec.tension = tension;
        let mut sim = Simulation::new(spec).unwrap();
        let mut pulling = 0;
        for _ in 0..40 {
            sim.step(25).unwrap();
            pulling += sim
                .contacts()
                .iter()
                .filter(|c| (0..3).map(|k| c.force[k] * c.branch[k]).sum::<f64>() < 0.0)
                .count();
        }
        pulling
    };
    let clamped = count_pulling(Tension::Clamped);
    let allowed = count_pulling(Tension::Allowed);
    println!("attractive contacts seen: clamped {clamped}, allowed {allowed}");
    assert_eq!(clamped, 0);
    assert!(allowed > 0);
}

#[test]
#[ignore]
fn throughput_of_the_paper_scene() {
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let mut spec = SimulationSpec::paper(linear(0.52));
            spec.track_contact_durations = std::env::var("GRANFLOW_TRACK").map_or(true, |v| v != "0");
            if let Ok(skin) = std::env::var("GRANFLOW_SKIN") {
                spec.skin = skin.parse().unwrap();
            }
            let t0 = std::time::Instant::now();
            let mut sim = Simulation::new(spec).unwrap();
            let setup = t0.elapsed().as_secs_f64();
            sim.step(20_000).unwrap();
            let s = sim.summary();
            let d = sim.domain();
            let gd = sim.parameters().shear_rate_per_s * sim.parameters().mean_diameter;
            let umax = sim
                .positions()
                .iter()
                .zip(sim.velocities())
                .map(|(r, v)| {
                    let u = d.peculiar_velocity(r, v);
                    (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt()
                })
                .fold(0.0, f64::max);
            let last = sim.samples().last().unwrap();
            println!(
                "max |u'| = {:.3} gdot D, rms u' = {:.3} gdot D",
                umax / gd,
                (2.0 * last.fluctuation_energy / sim.masses().iter().sum::<f64>()).sqrt() / gd
            );
            println!(
                "threads {threads}: N = {}, setup {setup:.2} s, {} steps in {:.2} s = {:.3e} particle-steps/s, {} rebuilds (every {:.0} steps), {} listed pairs, coordination {:.2}, packing {:?}",
                s.n_particles,
                s.steps,
                s.wall_seconds,
                s.particle_steps_per_second,
                s.neighbor_rebuilds,
                s.steps as f64 / s.neighbor_rebuilds as f64,
                sim.neighbor_pairs(),
                s.coordination.mean,
                s.packing
            );
        });
    }
}

/// Every touching pair by brute force over all pairs (minimum image).
fn touching_pairs(sim: &Simulation) -> Vec<(usize, usize)> {
    let (p, r) = (sim.positions(), sim.radii());
    let mut v = Vec::new();
    for i in 0..p.len() {
        for j in i + 1..p.len() {
            let (d, _) = sim.domain().separation(&p[i], &p[j]);
            if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() < r[i] + r[j] {
                v.push((i, j));
            }
        }
    }
    v
}

/// Summary bits, final state bits, final skin over D and the builds of a
/// run of `spec` on `threads` threads.
fn tuned_run(spec: SimulationSpec, threads: usize) -> (Vec<u64>, Vec<u64>, f64, u64) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let mut sim = Simulation::new(spec).unwrap();
        sim.run().unwrap();
        // No contact is missed by the list at the tuned skin.
        let listed: Vec<(usize, usize)> = sim.contacts().iter().map(|c| (c.i, c.j)).collect();
        assert_eq!(listed, touching_pairs(&sim));
        let s = sim.summary();
        (
            bits(&s),
            state_bits(&sim),
            s.skin_over_d,
            s.neighbor_rebuilds,
        )
    })
}

#[test]
fn adaptive_skin_grows_at_a_high_shear_rate_and_keeps_the_bits_deterministic() {
    // Dense and fast (phi 0.6, S = 10^-0.5): at the fixed 0.2 D the list is
    // rebuilt every few steps, so the tuner moves the skin up.
    let mut spec = small(8.0, 0.6, 10f64.powf(-0.5), 0.52);
    spec.strain = 10.0;
    spec.max_overlap_over_radius = 1.0;
    assert!(spec.adaptive_skin, "the default");
    let (s1, x1, skin1, builds1) = tuned_run(spec.clone(), 1);
    let (s2, x2, skin2, _) = tuned_run(spec.clone(), 2);
    assert_eq!((s1, x1, skin1), (s2, x2, skin2));
    assert!(skin1 > 0.3, "tuned skin {skin1} D");
    // The fixed skin stays where it is and needs more builds.
    spec.adaptive_skin = false;
    let (_, _, skin, builds) = tuned_run(spec, 1);
    assert_eq!(skin, 0.2);
    assert!(builds > 3 * builds1 / 2, "fixed {builds}, tuned {builds1}");
}

#[test]
fn adaptive_skin_stays_near_its_start_in_slow_dense_flow() {
    // phi 0.6, S = 0.01: about 70 steps between builds at 0.2 D, where the
    // cost C = p + B / tau is near its minimum (docs/performance.md).
    let mut spec = small(8.0, 0.6, 0.01, 0.52);
    spec.strain = 1.0;
    let (_, _, skin, _) = tuned_run(spec, 1);
    assert!((0.1..=0.35).contains(&skin), "tuned skin {skin} D");
}
