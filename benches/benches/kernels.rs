//! Force kernel per law and neighbour-list build (criterion; short groups).
//! Throughput is reported per pair evaluation (kernel) and per particle (build).
#![allow(missing_docs)]
use std::time::Duration;

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use granflow_core::contact::{Law, NormalLaw};
use granflow_core::engine::Simulation;
use granflow_core::neighbor::NeighborList;

fn kernel<L: NormalLaw>(law: L, xs: &[(f64, f64)]) -> f64 {
    xs.iter().map(|&(x, v)| law.force(x, v)).sum()
}

fn force_kernels(c: &mut Criterion) {
    let mut g = c.benchmark_group("force_kernel");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    // Overlaps up to 1% D, overlap rates up to 0.6 m/s.
    let xs: Vec<(f64, f64)> = (0..4096)
        .map(|k| {
            (
                1e-6 + 1e-4 * (k as f64 / 4096.0),
                0.6 * ((k * 7919 % 4096) as f64 / 2048.0 - 1.0),
            )
        })
        .collect();
    g.throughput(Throughput::Elements(xs.len() as u64));
    for name in granflow_benches::LAWS {
        let law = granflow_benches::law(name).unwrap();
        g.bench_with_input(BenchmarkId::from_parameter(name), &xs, |b, xs| match law {
            Law::Linear(l) => b.iter(|| kernel(black_box(l), xs)),
            Law::Hertz(l) => b.iter(|| kernel(black_box(l), xs)),
            Law::Power(l) => b.iter(|| kernel(black_box(l), xs)),
        });
    }
    g.finish();
}

fn neighbor_build(c: &mut Criterion) {
    let mut g = c.benchmark_group("neighbor_build");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    for &(phi, n) in &[(0.4, 1e3), (0.6, 1e3), (0.65, 1e3), (0.6, 1e4), (0.6, 1e5)] {
        let side = granflow_benches::side_for(n, phi);
        let spec =
            granflow_benches::scene(granflow_benches::law("linear").unwrap(), phi, 0.01, side);
        let skin = spec.skin * spec.diameter.mean();
        let sim = Simulation::new(spec).unwrap();
        let r_max = sim.radii().iter().cloned().fold(0.0, f64::max);
        let mut nl =
            NeighborList::new(sim.n_particles(), r_max, skin, sim.domain(), false).unwrap();
        g.throughput(Throughput::Elements(sim.n_particles() as u64));
        g.bench_function(
            BenchmarkId::new(format!("phi{phi}"), sim.n_particles()),
            |b| b.iter(|| nl.rebuild(sim.domain(), sim.positions(), sim.radii(), 0)),
        );
    }
    g.finish();
}

criterion_group!(benches, force_kernels, neighbor_build);
criterion_main!(benches);
