//! `granflow-membw`: how fast this machine's caches and memory stream bytes
//! on one and on several threads, for the account of where the step's time
//! goes (docs/performance.md, round 18).
//!
//! ```text
//! granflow-membw [--threads 1,2] [--sizes-kib 256,1024,...] [--rounds 5] [--seconds 0.2]
//! ```
//! For every working-set size (KiB, the kernel's arrays together) and
//! every thread count, per round and in turn (so that their ratios hold
//! on a machine whose speed drifts), it times two kernels over arrays of
//! `f64` cut into one contiguous part per thread:
//! * `read`: the sum of one array (four running sums), bytes read;
//! * `triad`: `a[i] = b[i] + s c[i]`, bytes read and written (24 B per
//!   element; the line fill before each write, another 8 B, is not
//!   counted, as in STREAM).
//!
//! Each measurement repeats the kernel until `--seconds` have passed, after
//! one untimed pass that brings the arrays into the cache they fit. Prints
//! one JSON object per kernel, size and thread count: the median GB/s
//! (1e9 B/s) over the rounds and every round's figure.

use std::time::Instant;

use rayon::prelude::*;

/// The kernels, in the order of the output.
const KERNELS: [&str; 4] = ["read", "read_fixed", "read_moving", "triad"];

/// Sum of `x` in four running sums (so the loop is not one long chain of
/// dependent additions).
fn read(x: &[f64]) -> f64 {
    let mut s = [0.0f64; 4];
    let quads = x.chunks_exact(4);
    let tail: f64 = quads.remainder().iter().sum();
    for q in quads {
        for k in 0..4 {
            s[k] += q[k];
        }
    }
    (s[0] + s[1]) + (s[2] + s[3]) + tail
}

/// `a = b + s c`, element by element.
fn triad(a: &mut [f64], b: &[f64], c: &[f64], s: f64) {
    for ((a, b), c) in a.iter_mut().zip(b).zip(c) {
        *a = b + s * c;
    }
}

/// Seconds per pass of `pass`, repeated for at least `seconds`.
fn time_passes(seconds: f64, mut pass: impl FnMut()) -> f64 {
    pass();
    let start = Instant::now();
    let mut passes = 0u64;
    loop {
        pass();
        passes += 1;
        let t = start.elapsed().as_secs_f64();
        if t >= seconds {
            return t / passes as f64;
        }
    }
}

fn list<T: std::str::FromStr>(flag: &str, s: &str) -> Vec<T> {
    let v: Option<Vec<T>> = s.split(',').map(|x| x.trim().parse().ok()).collect();
    match v {
        Some(v) if !v.is_empty() => v,
        _ => {
            eprintln!("granflow-membw: {flag} takes a comma-separated list of numbers, got {s:?}");
            std::process::exit(2);
        }
    }
}

fn one<T: std::str::FromStr>(flag: &str, s: &str) -> T {
    s.trim().parse().unwrap_or_else(|_| {
        eprintln!("granflow-membw: {flag} takes one number, got {s:?}");
        std::process::exit(2);
    })
}

fn main() {
    let mut threads: Vec<usize> = vec![1, 2];
    let mut sizes_kib: Vec<usize> = vec![
        256, 512, 1024, 2048, 4096, 6144, 8192, 12288, 16384, 24576, 32768, 65536, 262144,
    ];
    let (mut rounds, mut seconds) = (5usize, 0.2f64);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let value = it.next().unwrap_or_else(|| {
            eprintln!("granflow-membw: {flag} needs a value (see the module docs)");
            std::process::exit(2);
        });
        match flag.as_str() {
            "--threads" => threads = list(flag, value),
            "--sizes-kib" => sizes_kib = list(flag, value),
            "--rounds" => rounds = one(flag, value),
            "--seconds" => seconds = one(flag, value),
            _ => {
                eprintln!(
                    "granflow-membw: unknown option {flag}; allowed: --threads, --sizes-kib, --rounds, --seconds"
                );
                std::process::exit(2);
            }
        }
    }
    if threads.contains(&0) || rounds == 0 || seconds <= 0.0 || sizes_kib.contains(&0) {
        eprintln!("granflow-membw: --threads, --sizes-kib and --rounds must be positive, --seconds above 0");
        std::process::exit(2);
    }
    let pools = granflow_benches::thread_pools(&threads);
    for &kib in &sizes_kib {
        // Elements per array: `read` one array of the whole size, `triad`
        // three arrays of a third each.
        let n_read = kib * 1024 / 8;
        let n_triad = n_read / 3;
        let x: Vec<f64> = (0..n_read).map(|i| (i % 7) as f64).collect();
        let b: Vec<f64> = (0..n_triad).map(|i| (i % 5) as f64).collect();
        let c: Vec<f64> = (0..n_triad).map(|i| (i % 3) as f64).collect();
        let mut a = vec![0.0f64; n_triad];
        // Per thread count, per kernel: GB/s of each round.
        let mut gbs = vec![vec![Vec::new(); KERNELS.len()]; threads.len()];
        let mut sink = 0.0;
        for _ in 0..rounds {
            for (k, (&t, pool)) in threads.iter().zip(&pools).enumerate() {
                let part = n_read.div_ceil(t).max(1);
                // One thread runs on the calling thread (no pool overhead).
                let s = time_passes(seconds, || {
                    sink += if t == 1 {
                        read(&x)
                    } else {
                        pool.install(|| x.par_chunks(part).map(read).sum::<f64>())
                    };
                });
                gbs[k][0].push(8.0 * n_read as f64 / s / 1e9);
                // The same parts, thread k always on part k, or the parts
                // moved on by one thread every pass (several threads only).
                let assignments = if t > 1 {
                    &[(1, false), (2, true)][..]
                } else {
                    &[]
                };
                for &(slot, moves) in assignments {
                    let mut pass = 0usize;
                    let s = time_passes(seconds, || {
                        let turn = if moves { pass } else { 0 };
                        pass += 1;
                        sink += pool
                            .broadcast(|ctx| {
                                let p = (ctx.index() + turn) % t;
                                x.chunks(part).nth(p).map_or(0.0, read)
                            })
                            .iter()
                            .sum::<f64>();
                    });
                    gbs[k][slot].push(8.0 * n_read as f64 / s / 1e9);
                }
                let part = n_triad.div_ceil(t).max(1);
                let s = time_passes(seconds, || {
                    if t == 1 {
                        triad(&mut a, &b, &c, 3.0);
                        return;
                    }
                    pool.install(|| {
                        a.par_chunks_mut(part)
                            .zip(b.par_chunks(part))
                            .zip(c.par_chunks(part))
                            .for_each(|((a, b), c)| triad(a, b, c, 3.0));
                    });
                });
                gbs[k][3].push(24.0 * n_triad as f64 / s / 1e9);
            }
        }
        for (k, &t) in threads.iter().enumerate() {
            for (kernel, v) in KERNELS.iter().zip(&gbs[k]) {
                if t == 1 && kernel.starts_with("read_") {
                    continue;
                }
                let obj = serde_json::json!({
                    "kernel": kernel,
                    "size_kib": kib,
                    "threads": t,
                    "gb_per_s": granflow_benches::median(v),
                    "rounds": v,
                });
                println!("{obj}");
            }
        }
        // Keeps the sums (and so the reads) from being optimised away.
        if sink.is_nan() || a[0].is_nan() {
            eprintln!("granflow-membw: not a number");
        }
    }
}
