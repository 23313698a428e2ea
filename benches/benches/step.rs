//! One full step (criterion; short groups) of the paper's scene: every law
//! at phi = 0.4, 0.6, 0.65 and S = 1e-3, 10^-0.5 with N ~ 1e3, and the
//! linear law at phi = 0.6, S = 0.01 with N ~ 1e3, 1e4, 1e5 on 1 and 2
//! threads, and the same scene untracked and with contact durations tracked
//! at N ~ 1e3 and 1e5. Throughput = particle-steps (one step of one particle).
//! The engine defaults apply: the adaptive skin, and one thread below
//! `PARALLEL_MIN_PARTICLES` (20,000) grains, so the two-thread runs at
//! N ~ 1e3 and 1e4 step on one thread, as `granflow run` would.
#![allow(missing_docs)]
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use granflow_core::engine::Simulation;

const STEPS: u64 = 20;

fn bench_sim(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    id: BenchmarkId,
    mut sim: Simulation,
    threads: usize,
) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    // Leave the initial transient (the first rebuilds) behind.
    pool.install(|| sim.step(200).unwrap());
    g.throughput(Throughput::Elements(sim.n_particles() as u64 * STEPS));
    g.bench_function(id, |b| b.iter(|| pool.install(|| sim.step(STEPS).unwrap())));
}

fn grid(c: &mut Criterion) {
    let mut g = c.benchmark_group("step_grid");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(200))
        .measurement_time(Duration::from_secs(1));
    for name in granflow_benches::LAWS {
        for phi in [0.4, 0.6, 0.65] {
            for s in [1e-3, 10f64.powf(-0.5)] {
                let spec =
                    granflow_benches::scene(granflow_benches::law(name).unwrap(), phi, s, 10.0);
                let sim = Simulation::new(spec).unwrap();
                bench_sim(
                    &mut g,
                    BenchmarkId::new(name, format!("phi{phi}_S{s:.0e}")),
                    sim,
                    1,
                );
            }
        }
    }
    g.finish();
}

fn scaling(c: &mut Criterion) {
    let mut g = c.benchmark_group("step_scaling");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(200))
        .measurement_time(Duration::from_secs(2));
    for n in [1e3, 1e4, 1e5] {
        let side = granflow_benches::side_for(n, 0.6);
        let spec =
            granflow_benches::scene(granflow_benches::law("linear").unwrap(), 0.6, 0.01, side);
        let sim = Simulation::new(spec).unwrap();
        for threads in [1, 2] {
            bench_sim(
                &mut g,
                BenchmarkId::new(format!("linear_{threads}t"), sim.n_particles()),
                sim.clone(),
                threads,
            );
        }
    }
    g.finish();
}

/// What tracking contact durations costs (every case of the paper tracks
/// them): the linear law at phi = 0.6, S = 0.01 with N ~ 1e3 and 1e5, one
/// thread, untracked and tracked.
fn tracking(c: &mut Criterion) {
    let mut g = c.benchmark_group("step_tracking");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(200))
        .measurement_time(Duration::from_secs(2));
    for n in [1e3, 1e5] {
        let side = granflow_benches::side_for(n, 0.6);
        for track in [false, true] {
            let mut spec =
                granflow_benches::scene(granflow_benches::law("linear").unwrap(), 0.6, 0.01, side);
            spec.track_contact_durations = track;
            let sim = Simulation::new(spec).unwrap();
            let name = if track { "tracked" } else { "untracked" };
            bench_sim(&mut g, BenchmarkId::new(name, sim.n_particles()), sim, 1);
        }
    }
    g.finish();
}

criterion_group!(benches, grid, scaling, tracking);
criterion_main!(benches);
