//! `granflow-perf`: throughput runs of the sheared box and export of the
//! initial state as a LAMMPS data file (used by `peers/lammps_compare.py`).
//!
//! ```text
//! granflow-perf [--law linear|hertz-quarter|hertz-half] [--phi 0.6] [--s 0.01]
//!               [--side 10 | --n 1135] [--steps 20000 | --strain X] [--threads 1]
//!               [--fraction 50] [--skin auto | 0.2] [--inner-skin 0.05 | off] [--track] [--seed 1]
//!               [--avg-from-strain X] [--export-lammps FILE] [--repeat 1]
//!               [--max-overlap 0.5] [--mono] [--export-final FILE]
//!               [--parallel-min 20000] [--force-block 4096] [--aspect 1]
//! granflow-perf --alternate 1,2 [--ns 1e3,1e4,1e5] [--force-blocks 2048,4096]
//!               [--rounds 5] [--particle-steps 5e7 | --steps N] [scene options as above]
//! ```
//! `--alternate T1,T2,..` builds each scene once (one packing per entry of
//! `--ns`, or the `--n`/`--side` box), then per round runs a copy of every
//! scene with every thread count, one after the other: the runs of a round
//! follow each other directly and share no set-up, so their ratios hold on
//! a machine whose speed drifts. Each copy advances `--steps` steps, or
//! `ceil(P / n)` steps with `--particle-steps P` (the same work per scene).
//! Prints one JSON object per run, then one `"summary"` object per scene
//! and thread count: the median particle-steps/s, the median over rounds
//! of its ratio to the first thread count (same scene) and of its cost per
//! particle-step to the first scene's (same threads), each with a
//! distribution-free confidence interval of that median from the rounds
//! (`speedup_interval`, `cost_interval`; the sign-test order statistics of
//! [`granflow_benches::median_interval`] at >= 95 % where the rounds allow,
//! the coverage reached in `interval_coverage`: 6 rounds give the range,
//! 96.9 %): a target is decided only when its interval lies on one side
//! of it; `same_bits` says
//! whether every thread count ended in the same state, bit for bit.
//! `--force-blocks B1,B2,..` makes one scene per entry of `--ns` and per
//! force block size (the same packing; each size sums the forces in its
//! own fixed order, so the sizes differ in round-off only); with `--state
//! FILE` each size has its checkpoint `FILE.bB`.
//! `--aspect F` stretches the box along x (the flow direction and the
//! slowest index of the cell order) to F times y and z at the same volume:
//! the same particles with fewer cells per x-layer, so the pair loop's
//! second particles lie nearer in memory (docs/performance.md, round 11).
//! `--force-block N` sets `force_block_particles` (particles per force
//! block, a multiple of 128; engine docs, "Parallel determinism").
//! `--state FILE` starts from the checkpoint FILE when it exists (written
//! by an earlier run with the same scene options) and otherwise builds the
//! scene and writes its checkpoint there first: the packing of a large box
//! (35 s at 1e5 particles) is then paid once across a series of runs, and
//! two builds of granflow start from the same state.
//! `--parallel-min N` sets `parallel_min_particles` (below N particles a
//! step runs on one thread; 0 makes `--threads 2` parallel at any size).
//! `--skin X` fixes the Verlet skin at X D; without it (or `--skin auto`)
//! the engine tunes it from 0.2 D (`SimulationSpec::adaptive_skin`).
//! `--inner-skin X` sets the inner list's skin to X D (default 0.05,
//! `SimulationSpec::inner_skin`; same bits, less work per step), `off`
//! uses the cell build's list alone.
//! `--max-overlap` sets `max_overlap_over_radius` (the overlap safety limit,
//! a fraction of the smaller radius in (0, 1]; default 0.5): the paper's
//! S = 10^-0.5 points with the linear law and beta = 1/4 at high phi need 1.
//! `--mono` makes every grain one mean diameter D (instead of uniform in
//! [0.9 D, 1.1 D]): the Hertz laws then map exactly onto one LAMMPS atom type.
//! `--export-final` writes `id x y z vx vy vz` (ids from 1 as in the LAMMPS
//! data file, SI units) after the steps of the first repetition.
//! `--n` sets the cubic box side holding about that many particles at the
//! given solid fraction ([`granflow_benches::side_for`]; `--n 1e5` for the
//! scaling runs).
//! Prints one JSON object per repetition: particles, steps, wall seconds,
//! particle-steps/s, rebuilds, listed pairs, and tau*_xy, tau*_yy and the
//! coordination averaged over the samples after `--avg-from-strain`; with
//! `--track`, the contacts ended and their summed durations in steps
//! (`contacts_ended`, `contact_steps_ended`, over every sample).

use std::io::Write;

use granflow_core::contact::NormalLaw;
use granflow_core::engine::{Simulation, TimeStep};
use granflow_core::Result;

#[derive(Clone)]
struct Args {
    law: String,
    phi: f64,
    s: f64,
    side: f64,
    n: Option<f64>,
    steps: Option<u64>,
    strain: Option<f64>,
    threads: usize,
    fraction: f64,
    /// None: adaptive.
    skin: Option<f64>,
    /// `--inner-skin X | off` (D): the inner list
    /// (`SimulationSpec::inner_skin`); None: the spec's default.
    inner_skin: Option<Option<f64>>,
    track: bool,
    seed: u64,
    avg_from: f64,
    export: Option<String>,
    export_final: Option<String>,
    repeat: usize,
    sample_interval: u64,
    max_overlap: f64,
    mono: bool,
    parallel_min: Option<usize>,
    force_block: Option<usize>,
    force_blocks: Vec<usize>,
    /// `--aspect`: box length in x over y (= z), same volume.
    aspect: f64,
    /// `--alternate`: thread counts to alternate (empty: the plain mode).
    alternate: Vec<usize>,
    /// `--ns`: particle counts of the alternated scenes.
    ns: Vec<f64>,
    rounds: usize,
    particle_steps: Option<f64>,
    state: Option<String>,
}

/// Comma-separated numbers of option `k`.
fn list(k: &str, v: &str) -> std::result::Result<Vec<f64>, String> {
    v.split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|e| format!("{k}: {x:?}: {e}"))
        })
        .collect()
}

fn parse() -> std::result::Result<Args, String> {
    let mut a = Args {
        law: "linear".into(),
        phi: 0.6,
        s: 0.01,
        side: 10.0,
        n: None,
        steps: None,
        strain: None,
        threads: 1,
        fraction: 50.0,
        skin: None,
        inner_skin: None,
        track: false,
        seed: 1,
        avg_from: 0.0,
        export: None,
        export_final: None,
        repeat: 1,
        sample_interval: 100,
        max_overlap: granflow_core::engine::MAX_OVERLAP_OVER_RADIUS,
        mono: false,
        parallel_min: None,
        force_block: None,
        force_blocks: Vec::new(),
        aspect: 1.0,
        alternate: Vec::new(),
        ns: Vec::new(),
        rounds: 5,
        particle_steps: None,
        state: None,
    };
    let mut it = std::env::args().skip(1);
    while let Some(k) = it.next() {
        if k == "--track" {
            a.track = true;
            continue;
        }
        if k == "--mono" {
            a.mono = true;
            continue;
        }
        let v = it.next().ok_or(format!("{k} needs a value"))?;
        let num = |v: &str| v.parse::<f64>().map_err(|e| format!("{k}: {e}"));
        match k.as_str() {
            "--law" => a.law = v,
            "--phi" => a.phi = num(&v)?,
            "--s" => a.s = num(&v)?,
            "--side" => a.side = num(&v)?,
            "--n" => a.n = Some(num(&v)?),
            "--steps" => a.steps = Some(num(&v)? as u64),
            "--strain" => a.strain = Some(num(&v)?),
            "--threads" => a.threads = num(&v)? as usize,
            "--fraction" => a.fraction = num(&v)?,
            "--skin" => a.skin = if v == "auto" { None } else { Some(num(&v)?) },
            "--inner-skin" => a.inner_skin = Some(if v == "off" { None } else { Some(num(&v)?) }),
            "--seed" => a.seed = num(&v)? as u64,
            "--parallel-min" => a.parallel_min = Some(num(&v)? as usize),
            "--force-block" => a.force_block = Some(num(&v)? as usize),
            "--avg-from-strain" => a.avg_from = num(&v)?,
            "--export-lammps" => a.export = Some(v),
            "--export-final" => a.export_final = Some(v),
            "--repeat" => a.repeat = num(&v)? as usize,
            "--sample-interval" => a.sample_interval = num(&v)? as u64,
            "--max-overlap" => a.max_overlap = num(&v)?,
            "--alternate" => {
                a.alternate = list(&k, &v)?.into_iter().map(|t| t as usize).collect();
                if a.alternate.contains(&0) {
                    return Err(format!("{k}: thread counts are at least 1"));
                }
            }
            "--ns" => a.ns = list(&k, &v)?,
            "--force-blocks" => {
                a.force_blocks = list(&k, &v)?.into_iter().map(|b| b as usize).collect();
            }
            "--aspect" => {
                a.aspect = num(&v)?;
                if !(a.aspect.is_finite() && a.aspect > 0.0) {
                    return Err(format!("{k}: {v:?}: a positive length ratio"));
                }
            }
            "--rounds" => a.rounds = (num(&v)? as usize).max(1),
            "--particle-steps" => a.particle_steps = Some(num(&v)?),
            "--state" => a.state = Some(v),
            _ => return Err(format!("unknown option {k}")),
        }
    }
    if let Some(n) = a.n {
        a.side = granflow_benches::side_for(n, a.phi);
    }
    if a.state.is_some() && a.ns.len() > 1 {
        return Err("--state holds one scene: not with a list of --ns".into());
    }
    if !a.force_blocks.is_empty() && a.alternate.is_empty() {
        return Err("--force-blocks is for --alternate (use --force-block)".into());
    }
    Ok(a)
}

/// Write the current state as a LAMMPS `atom_style sphere` data file
/// (triclinic box with zero tilt, SI units, one atom type).
fn export_lammps(sim: &Simulation, path: &str) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    let l = sim.domain().length();
    let rho = sim.spec().density;
    writeln!(f, "granflow initial state (atom_style sphere, SI units)\n")?;
    writeln!(f, "{} atoms\n1 atom types\n", sim.n_particles())?;
    writeln!(f, "0 {:.17e} xlo xhi", l[0])?;
    writeln!(f, "0 {:.17e} ylo yhi", l[1])?;
    writeln!(f, "0 {:.17e} zlo zhi", l[2])?;
    writeln!(f, "0 0 0 xy xz yz\n\nAtoms # sphere\n")?;
    for (i, (r, rad)) in sim.positions().iter().zip(sim.radii()).enumerate() {
        writeln!(
            f,
            "{} 1 {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}",
            i + 1,
            2.0 * rad,
            rho,
            r[0],
            r[1],
            r[2]
        )?;
    }
    writeln!(f, "\nVelocities\n")?;
    for (i, v) in sim.velocities().iter().enumerate() {
        writeln!(
            f,
            "{} {:.17e} {:.17e} {:.17e} 0 0 0",
            i + 1,
            v[0],
            v[1],
            v[2]
        )?;
    }
    Ok(())
}

/// Write `id x y z vx vy vz` of every particle (ids from 1).
fn export_final(sim: &Simulation, path: &str) -> std::io::Result<()> {
    let mut f = std::io::BufWriter::new(std::fs::File::create(path)?);
    for (i, (r, v)) in sim.positions().iter().zip(sim.velocities()).enumerate() {
        writeln!(
            f,
            "{} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e} {:.17e}",
            i + 1,
            r[0],
            r[1],
            r[2],
            v[0],
            v[1],
            v[2]
        )?;
    }
    Ok(())
}

/// The law of `--law`.
fn law_of(a: &Args) -> Result<granflow_core::contact::Law> {
    granflow_benches::law(&a.law).ok_or(granflow_core::Error::InvalidParameter {
        name: "law",
        value: a.law.clone(),
        allowed: "linear, hertz-quarter or hertz-half",
    })
}

/// The scene of the options in a cubic box of `side` mean diameters.
fn spec_of(a: &Args, side: f64) -> Result<granflow_core::engine::SimulationSpec> {
    let law = law_of(a)?;
    let mut spec = granflow_benches::scene(law, a.phi, a.s, side);
    if a.aspect != 1.0 {
        // The same volume, x (the flow, the slowest cell index) `aspect`
        // times y and z.
        let [lx, ly, lz] = spec.box_size;
        let f = a.aspect.cbrt();
        spec.box_size = [lx * f * f, ly / f, lz / f];
    }
    spec.dt = TimeStep::LinearContactFraction {
        fraction: a.fraction,
        restitution: None,
    };
    if let Some(skin) = a.skin {
        spec.skin = skin;
        spec.adaptive_skin = false;
    }
    if let Some(x) = a.inner_skin {
        spec.inner_skin = x;
    }
    spec.seed = a.seed;
    if let Some(n) = a.parallel_min {
        spec.parallel_min_particles = n;
    }
    if let Some(n) = a.force_block {
        spec.force_block_particles = n;
    }
    spec.track_contact_durations = a.track;
    spec.sample_interval = a.sample_interval;
    spec.max_overlap_over_radius = a.max_overlap;
    if a.mono {
        spec.diameter = granflow_core::scene::SizeDistribution::Monodisperse {
            diameter: spec.diameter.mean(),
        };
    }
    Ok(spec)
}

/// The scene of the options in a box of `side`, from the checkpoint of
/// `--state` when it exists (else built, and written there).
fn build(a: &Args, side: f64) -> Result<Simulation> {
    let spec = spec_of(a, side)?;
    let io = |p: &str, e: std::io::Error| granflow_core::Error::InvalidParameter {
        name: "state",
        value: format!("{p}: {e}"),
        allowed: "a readable checkpoint or a writable path",
    };
    match a.state.as_deref() {
        Some(p) if std::path::Path::new(p).exists() => {
            let bytes = std::fs::read(p).map_err(|e| io(p, e))?;
            Simulation::resume(spec, &bytes)
        }
        Some(p) => {
            let sim = Simulation::new(spec)?;
            std::fs::write(p, sim.checkpoint()).map_err(|e| io(p, e))?;
            Ok(sim)
        }
        None => Simulation::new(spec),
    }
}

fn one(a: &Args, first: bool) -> Result<String> {
    let mut sim = build(a, a.side)?;
    let law = sim.spec().law;
    if let Some(p) = &a.export {
        export_lammps(&sim, p).map_err(|e| granflow_core::Error::InvalidParameter {
            name: "export-lammps",
            value: format!("{p}: {e}"),
            allowed: "a writable path",
        })?;
    }
    let run = *sim.parameters();
    let steps = match (a.steps, a.strain) {
        (Some(n), _) => n,
        (None, Some(g)) => (g / (run.shear_rate_per_s * run.dt)).ceil() as u64,
        (None, None) => 20_000,
    };
    sim.step(steps)?;
    if let (Some(p), true) = (&a.export_final, first) {
        export_final(&sim, p).map_err(|e| granflow_core::Error::InvalidParameter {
            name: "export-final",
            value: format!("{p}: {e}"),
            allowed: "a writable path",
        })?;
    }
    let s = sim.summary();
    let scale =
        1.0 / (sim.spec().density * run.mean_diameter.powi(2) * run.shear_rate_per_s.powi(2));
    let tail: Vec<_> = sim
        .samples()
        .iter()
        .filter(|x| x.strain > a.avg_from)
        .collect();
    let mean = |f: &dyn Fn(&granflow_core::measure::Sample) -> f64| {
        tail.iter().map(|x| f(x)).sum::<f64>() / tail.len().max(1) as f64
    };
    let txy = mean(&|x| (x.kinetic.xy + x.contact.xy) * scale);
    let tyy = mean(&|x| (x.kinetic.yy + x.contact.yy) * scale);
    let z = mean(&|x| x.coordination);
    // Contacts ended and their summed durations (steps) over every sample,
    // with `--track`: exact integers, to compare builds bit for bit.
    let ended = a.track.then(|| {
        let all = sim.samples().iter();
        let count: u64 = all.clone().map(|x| x.ended_contacts).sum();
        (count, all.map(|x| x.ended_contact_steps).sum::<u64>())
    });
    let out = serde_json::json!({
        "engine": "granflow",
        "law": a.law, "phi": a.phi, "s": a.s, "side": a.side,
        "threads": s.threads,
        "n_particles": s.n_particles, "steps": s.steps, "dt": run.dt,
        "strain": s.strain, "wall_seconds": s.wall_seconds,
        "particle_steps_per_second": s.particle_steps_per_second,
        "neighbor_rebuilds": s.neighbor_rebuilds,
        "skin_over_d": s.skin_over_d,
        "listed_pairs": sim.neighbor_pairs(),
        "outer_pairs": sim.outer_neighbor_pairs(),
        "inner_filters": sim.inner_filters(),
        "avg_samples": tail.len(),
        "tau_xy": txy, "tau_yy": tyy, "coordination": z,
        "contacts_ended": ended.map(|e| e.0),
        "contact_steps_ended": ended.map(|e| e.1),
        "shear_rate_per_s": run.shear_rate_per_s,
        "max_overlap_over_radius": a.max_overlap, "mono": a.mono,
        "law_k": law.stiffness(), "law_c": law.damping(),
        "law_alpha": law.alpha(), "law_beta": law.beta(),
        "density": sim.spec().density, "mean_diameter": run.mean_diameter,
    });
    Ok(out.to_string())
}

/// `--alternate`: every scene with every thread count, round after round,
/// each run on a copy of the scene as built (see the module docs).
fn alternate(a: &Args) -> Result<()> {
    let sides: Vec<f64> = if a.ns.is_empty() {
        vec![a.side]
    } else {
        a.ns.iter()
            .map(|&n| granflow_benches::side_for(n, a.phi))
            .collect()
    };
    let pools = granflow_benches::thread_pools(&a.alternate);
    let blocks: Vec<Option<usize>> = if a.force_blocks.is_empty() {
        vec![a.force_block]
    } else {
        a.force_blocks.iter().map(|&b| Some(b)).collect()
    };
    let mut scenes = Vec::new();
    for &side in &sides {
        for &block in &blocks {
            let mut b = a.clone();
            b.force_block = block;
            if let (Some(p), Some(n), true) = (&a.state, block, blocks.len() > 1) {
                b.state = Some(format!("{p}.b{n}"));
            }
            scenes.push(build(&b, side)?);
        }
    }
    let steps: Vec<u64> = (scenes.iter())
        .map(|s| match (a.particle_steps, a.steps) {
            (Some(p), _) => (p / s.n_particles() as f64).ceil().max(1.0) as u64,
            (None, Some(n)) => n,
            (None, None) => 20_000,
        })
        .collect();
    let (nt, ns) = (a.alternate.len(), scenes.len());
    // speed[round][scene][thread]
    let mut speed = vec![vec![vec![0.0f64; nt]; ns]; a.rounds];
    let mut same_bits = vec![true; ns];
    for (round, row) in speed.iter_mut().enumerate() {
        for (k, scene) in scenes.iter().enumerate() {
            let mut first: Option<Vec<u64>> = None;
            for (t, pool) in pools.iter().enumerate() {
                let mut sim = scene.clone();
                let t0 = std::time::Instant::now();
                pool.install(|| sim.step(steps[k]))?;
                let wall = t0.elapsed().as_secs_f64();
                let v = steps[k] as f64 * sim.n_particles() as f64 / wall;
                row[k][t] = v;
                let bits: Vec<u64> = (sim.positions().iter().chain(sim.velocities()))
                    .flatten()
                    .map(|x| x.to_bits())
                    .collect();
                match &first {
                    None => first = Some(bits),
                    Some(b) => same_bits[k] &= *b == bits,
                }
                let out = serde_json::json!({
                    "round": round, "n_particles": sim.n_particles(),
                    "force_block": sim.spec().force_block_particles,
                    "threads": a.alternate[t], "steps": steps[k],
                    "wall_seconds": wall, "particle_steps_per_second": v,
                });
                println!("{out}");
            }
        }
    }
    for k in 0..ns {
        for t in 0..nt {
            let of = |f: &dyn Fn(&Vec<Vec<f64>>) -> f64| {
                granflow_benches::median(&speed.iter().map(f).collect::<Vec<_>>())
            };
            let ci = |f: &dyn Fn(&Vec<Vec<f64>>) -> f64| {
                let v: Vec<f64> = speed.iter().map(f).collect();
                granflow_benches::median_interval(&v, 0.95)
            };
            let (s_lo, s_hi, coverage) = ci(&|r| r[k][t] / r[k][0]);
            let (c_lo, c_hi, _) = ci(&|r| r[0][t] / r[k][t]);
            let out = serde_json::json!({
                "summary": true,
                "n_particles": scenes[k].n_particles(),
                "force_block": scenes[k].spec().force_block_particles,
                "threads": a.alternate[t],
                "rounds": a.rounds,
                "median_particle_steps_per_second": of(&|r| r[k][t]),
                "median_speedup_over_first_threads": of(&|r| r[k][t] / r[k][0]),
                "median_cost_over_first_scene": of(&|r| r[0][t] / r[k][t]),
                "speedup_interval": [s_lo, s_hi],
                "cost_interval": [c_lo, c_hi],
                "interval_coverage": coverage,
                "same_bits": same_bits[k],
            });
            println!("{out}");
        }
    }
    Ok(())
}

fn main() {
    let a = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("granflow-perf: {e}");
            std::process::exit(2);
        }
    };
    if !a.alternate.is_empty() {
        if let Err(e) = alternate(&a) {
            eprintln!("granflow-perf: {e}");
            std::process::exit(1);
        }
        return;
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        for k in 0..a.repeat {
            match one(&a, k == 0) {
                Ok(s) => println!("{s}"),
                Err(e) => {
                    eprintln!("granflow-perf: {e}");
                    std::process::exit(1);
                }
            }
        }
    });
}
