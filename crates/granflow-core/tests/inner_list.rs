//! The inner list (`neighbor` module docs, "Inner list"): fewer pairs tested
//! per step, and every result the same bits as with the cell build's list
//! alone, for any thread count, force block size, step-call boundaries and
//! checkpoint cut.

use granflow_core::contact::{Law, Linear};
use granflow_core::engine::{Simulation, SimulationSpec, Summary, FORCE_BLOCK_PARTICLES};
use granflow_core::Error;

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// The paper's linear law in an 8 D box (about 580 grains) at `phi` and
/// shear rate `s`, contact durations tracked, a sample every 7 steps, the
/// parallel path even in this small box.
fn scene(phi: f64, s: f64, inner: Option<f64>) -> SimulationSpec {
    let mut spec = SimulationSpec::paper(Law::Linear(Linear::new(1.0e4, 0.52).unwrap()));
    spec.box_size = [8.0; 3];
    spec.solid_fraction = phi;
    spec.shear_rate = s;
    spec.sample_interval = 7;
    spec.parallel_min_particles = 0;
    spec.inner_skin = inner;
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

/// Everything observable, bit for bit (`Debug` prints floats round-trip),
/// and the checkpoint's length (its bytes hold the wall time too; what they
/// restore is checked by `runs_resume_across_inner_skins`).
fn state(sim: &Simulation) -> (String, usize) {
    let text = format!(
        "{} {:?} {:?} {:?} {:?} {} {}",
        sim.steps(),
        sim.positions(),
        sim.velocities(),
        sim.samples(),
        sim.contacts(),
        physics(&sim.summary()),
        sim.neighbor_rebuilds()
    );
    (text, sim.checkpoint().len())
}

/// Three calls of `steps` steps on `threads` threads; the state after each,
/// and the pairs in use against the cell build's with the inner filters.
fn run(
    spec: SimulationSpec,
    threads: usize,
    steps: u64,
) -> (Vec<(String, usize)>, usize, usize, u64) {
    pool(threads).install(|| {
        let mut sim = Simulation::new(spec).unwrap();
        let mut out = Vec::new();
        for _ in 0..3 {
            sim.step(steps).unwrap();
            out.push(state(&sim));
        }
        (
            out,
            sim.neighbor_pairs(),
            sim.outer_neighbor_pairs(),
            sim.inner_filters(),
        )
    })
}

#[test]
fn the_inner_list_changes_no_bit() {
    // Fixed skin, then the adaptive one; one force block, then blocks of
    // 128 grains (halo entries); one and two threads.
    for (adaptive, block, threads) in [
        (false, FORCE_BLOCK_PARTICLES, 1),
        (false, 128, 2),
        (true, 128, 1),
    ] {
        let spec = |inner| {
            let mut spec = scene(0.6, 0.01, inner);
            spec.adaptive_skin = adaptive;
            spec.force_block_particles = block;
            spec
        };
        let (plain, p0, o0, f0) = run(spec(None), threads, 400);
        let (inner, p1, o1, f1) = run(spec(Some(0.05)), threads, 400);
        assert_eq!((p0, f0), (o0, 0), "no inner list without an inner skin");
        println!("adaptive {adaptive}, block {block}, {threads} threads: {p1} of {o1} pairs, {f1} filters");
        assert!(p1 * 10 < o1 * 8, "the inner list holds {p1} of {o1} pairs");
        assert!(f1 > 3 * 3, "{f1} filters in 1200 steps");
        for (k, (a, b)) in plain.iter().zip(&inner).enumerate() {
            assert!(
                a.0 == b.0,
                "call {k}: the states differ (adaptive {adaptive}, block {block})"
            );
            assert_eq!(a.1, b.1, "call {k}: the checkpoints differ in length");
        }
    }
}

#[test]
fn runs_resume_across_inner_skins() {
    let total = 900;
    let reference = pool(1).install(|| {
        let mut sim = Simulation::new(scene(0.6, 0.01, None)).unwrap();
        sim.step(total).unwrap();
        state(&sim).0
    });
    for (cut, before, after) in [
        (333, Some(0.05), None),
        (500, None, Some(0.03)),
        (610, Some(0.05), Some(0.05)),
    ] {
        let bytes = pool(2).install(|| {
            let mut sim = Simulation::new(scene(0.6, 0.01, before)).unwrap();
            sim.step(cut).unwrap();
            sim.checkpoint()
        });
        let mut sim = Simulation::resume(scene(0.6, 0.01, after), &bytes).unwrap();
        sim.step(total - cut).unwrap();
        assert!(
            state(&sim).0 == reference,
            "cut at {cut}: {before:?} -> {after:?} differs"
        );
    }
}

#[test]
fn the_inner_list_stays_off_where_it_would_not_pay() {
    // At S = 0.1 an inner skin of 0.05 D lasts about 3 steps between
    // filters, below INNER_MIN_STEPS: after the first build interval the
    // cell build's list is used alone, with the same bits.
    let (plain, ..) = run(scene(0.6, 0.1, None), 1, 200);
    let (inner, pairs, outer, filters) = run(scene(0.6, 0.1, Some(0.05)), 1, 200);
    assert_eq!(pairs, outer, "the inner list is still in use");
    assert!(filters < 20, "{filters} filters in 600 steps");
    assert!(plain == inner);
}

#[test]
fn an_inner_skin_outside_0_1_is_refused() {
    for bad in [0.0, -0.1, 1.5, f64::NAN] {
        match Simulation::new(scene(0.6, 0.01, Some(bad))) {
            Err(e @ Error::InvalidParameter { .. }) => {
                let m = e.to_string();
                assert!(
                    m.contains("inner_skin") && m.contains("a fraction of D in (0, 1]"),
                    "{m}"
                );
            }
            Err(e) => panic!("{bad}: expected an invalid-parameter error, got {e}"),
            Ok(_) => panic!("{bad}: accepted"),
        }
    }
}
