//! Checkpoints: a run saved and resumed continues to the bit as the
//! uninterrupted run, for any thread count and any point of the step cycle;
//! a damaged or foreign checkpoint is a clear error.

use granflow_core::contact::{Hertz, Law, Linear, Tension};
use granflow_core::engine::{Simulation, SimulationSpec, Summary};
use granflow_core::Error;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// A small dense scene at a high shear rate: many rebuilds and contacts.
fn scene(law: Law) -> SimulationSpec {
    let mut spec = SimulationSpec::paper(law);
    spec.box_size = [6.0; 3];
    spec.solid_fraction = 0.6;
    spec.shear_rate = 0.1;
    spec.sample_interval = 7;
    // Several threads take the parallel path even in this small box.
    spec.parallel_min_particles = 0;
    spec
}

/// The summary without its cost fields (they measure the process).
fn physics(s: &Summary) -> String {
    let mut s = s.clone();
    s.wall_seconds = 0.0;
    s.particle_steps_per_second = 0.0;
    s.threads = 0;
    format!("{s:?}")
}

/// Everything observable, bit for bit (`Debug` prints floats round-trip).
fn state(sim: &Simulation) -> String {
    format!(
        "{} {:?} {:?} {:?} {:?} {} {}",
        sim.steps(),
        sim.positions(),
        sim.velocities(),
        sim.samples(),
        sim.contacts(),
        physics(&sim.summary()),
        sim.neighbor_rebuilds()
    )
}

fn laws() -> Vec<Law> {
    vec![
        Law::Linear(Linear::new(1.0e4, 0.52).unwrap()),
        Law::Hertz(Hertz::new(1.0e6, 5.80, 0.25).unwrap()),
    ]
}

#[test]
fn resumed_runs_continue_to_the_bit() {
    let total = 1500;
    for law in laws() {
        let reference = pool(1).install(|| {
            let mut sim = Simulation::new(scene(law)).unwrap();
            sim.step(total).unwrap();
            state(&sim)
        });
        // Cut points: inside a sample interval, on a sample, and across
        // thread counts in both directions.
        for (cut, before, after) in [(1, 1, 1), (500, 1, 2), (700, 2, 1), (1499, 2, 2)] {
            let bytes = pool(before).install(|| {
                let mut sim = Simulation::new(scene(law)).unwrap();
                sim.step(cut).unwrap();
                sim.checkpoint()
            });
            let resumed = pool(after).install(|| {
                let mut sim = Simulation::resume(scene(law), &bytes).unwrap();
                sim.step(total - cut).unwrap();
                state(&sim)
            });
            assert!(
                resumed == reference,
                "{}: cut at step {cut} ({before} -> {after} threads) differs",
                law.name()
            );
        }
    }
}

#[test]
fn a_resumed_state_is_the_saved_state() {
    let mut sim = Simulation::new(scene(laws()[0])).unwrap();
    sim.step(333).unwrap();
    let bytes = sim.checkpoint();
    let back = Simulation::resume(scene(laws()[0]), &bytes).unwrap();
    assert_eq!(state(&back), state(&sim));
    // Saving the resumed state gives the same bytes.
    assert_eq!(back.checkpoint(), bytes);
}

#[test]
fn clamped_law_without_duration_tracking_resumes() {
    let mut spec = scene(Law::Hertz(Hertz::new(1.0e6, 75.26, 0.5).unwrap()));
    spec.tension = Tension::Clamped;
    spec.track_contact_durations = false;
    let mut a = Simulation::new(spec.clone()).unwrap();
    a.step(900).unwrap();
    let mut b = Simulation::new(spec.clone()).unwrap();
    b.step(450).unwrap();
    let mut b = Simulation::resume(spec, &b.checkpoint()).unwrap();
    b.step(450).unwrap();
    assert_eq!(state(&a), state(&b));
}

fn bad_checkpoint(r: Result<Simulation, Error>) -> String {
    match r {
        Err(Error::BadCheckpoint(m)) => m,
        Err(e) => panic!("expected a bad-checkpoint error, got {e}"),
        Ok(_) => panic!("expected a bad-checkpoint error, got a simulation"),
    }
}

#[test]
fn another_case_is_refused_naming_the_field() {
    let law = laws()[0];
    let mut sim = Simulation::new(scene(law)).unwrap();
    sim.step(10).unwrap();
    let bytes = sim.checkpoint();
    let mut other = scene(law);
    other.shear_rate = 0.01;
    let m = bad_checkpoint(Simulation::resume(other, &bytes));
    assert_eq!(
        m,
        "written for a different case (shear_rate: 0.1 in the checkpoint, shear_rate: 0.01 now)"
    );
    let mut other = scene(law);
    other.seed = 2;
    let m = bad_checkpoint(Simulation::resume(other, &bytes));
    assert!(m.contains("seed: 1 in the checkpoint, seed: 2 now"), "{m}");
}

#[test]
fn truncated_and_corrupted_checkpoints_are_errors_not_panics() {
    let law = laws()[0];
    let mut sim = Simulation::new(scene(law)).unwrap();
    sim.step(20).unwrap();
    let bytes = sim.checkpoint();
    // Truncations at a spread of lengths (every length is covered by the
    // format's unit test).
    for n in (0..bytes.len()).step_by(bytes.len() / 97 + 1) {
        let m = bad_checkpoint(Simulation::resume(scene(law), &bytes[..n]));
        assert!(
            m.starts_with("truncated") || m.starts_with("not a granflow checkpoint"),
            "{n}: {m}"
        );
    }
    let mut flipped = bytes.clone();
    let k = bytes.len() / 2;
    flipped[k] ^= 1;
    assert_eq!(
        bad_checkpoint(Simulation::resume(scene(law), &flipped)),
        "corrupted: the checksum does not match the contents"
    );
    // Formats 1 (before the adaptive skin) and 2 (before force blocks) are
    // refused by name.
    for (bytes, old) in [
        (b"GFLOWCKP\x01\0\0\0", "checkpoint format 1; "),
        (b"GFLOWCKP\x02\0\0\0", "checkpoint format 2; "),
    ] {
        let m = bad_checkpoint(Simulation::resume(scene(law), bytes));
        assert!(m.starts_with(old), "{m}");
        assert!(m.ends_with("reads format 3"), "{m}");
    }
    let m = bad_checkpoint(Simulation::resume(scene(law), b"PK\x03\x04 a zip file"));
    assert_eq!(m, "not a granflow checkpoint (wrong magic bytes)");
}

#[test]
fn payload_damage_behind_a_valid_checksum_never_panics() {
    // A checkpoint altered and re-checksummed (not by this code) must give
    // an error or a state that steps without panicking: every array length
    // and index is checked on the way in.
    use granflow_core::checkpoint::{fnv1a64, GRANFLOW_VERSION};
    let law = laws()[0];
    let mut sim = Simulation::new(scene(law)).unwrap();
    sim.step(40).unwrap();
    let bytes = sim.checkpoint();
    let start = 8 + 4 + 8 + GRANFLOW_VERSION.len() + 8;
    let end = bytes.len() - 8;
    let (mut errors, mut ran) = (0, 0);
    for k in (start..end).step_by((end - start) / 600 + 1) {
        for mask in [0x01u8, 0x80] {
            let mut b = bytes.clone();
            b[k] ^= mask;
            let sum = fnv1a64(&b[..end]);
            b[end..].copy_from_slice(&sum.to_le_bytes());
            let r = std::panic::catch_unwind(|| match Simulation::resume(scene(law), &b) {
                Ok(mut s) => {
                    let _ = s.step(5);
                    let _ = s.summary();
                    let _ = s.contacts();
                    true
                }
                Err(_) => false,
            });
            match r {
                Ok(true) => ran += 1,
                Ok(false) => errors += 1,
                Err(_) => panic!("a damaged byte at {k} (mask {mask:#x}) panicked"),
            }
        }
    }
    println!("{errors} damaged checkpoints refused, {ran} resumed and stepped");
    assert!(errors > 0 && ran > 0);
}

#[test]
fn the_adaptive_skin_moves_in_these_runs_and_resumes_with_its_trial() {
    // The resume tests above cover the adaptive skin only if it moves:
    // check that it does in their scene, and resume in the middle of a trial.
    let law = laws()[0];
    let mut full = Simulation::new(scene(law)).unwrap();
    full.step(1500).unwrap();
    let skin = full.summary().skin_over_d;
    assert!(skin != 0.2, "the skin never moved ({skin} D)");
    for cut in [3, 401, 999] {
        let mut a = Simulation::new(scene(law)).unwrap();
        a.step(cut).unwrap();
        let mut b = Simulation::resume(scene(law), &a.checkpoint()).unwrap();
        b.step(1500 - cut).unwrap();
        assert_eq!(state(&b), state(&full), "cut at {cut}");
        assert_eq!(physics(&b.summary()), physics(&full.summary()));
    }
}
