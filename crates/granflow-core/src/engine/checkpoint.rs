//! Saving and resuming the full state of a [`Simulation`] (file format:
//! [`crate::checkpoint`]).
//!
//! A checkpoint holds everything the next step reads: the step count, the
//! Lees–Edwards offset, the public and the working (cell-ordered) particle
//! arrays with their permutation, the pair list with its image codes, contact
//! births and displacement tracking, the contact sums of the current sample
//! interval, the completed-contact counts, every sample so far and the
//! packing report, and the adaptive skin's state. What it leaves out is either fixed by the spec (cells,
//! stencils, masses from the radii, the time step) or scratch rewritten
//! before it is read (pair forces, per-chunk statistics, image shifts). The
//! random generator is used only to build the initial state, so nothing of it
//! is left to save. A resumed run therefore continues to the bit as the
//! uninterrupted one, for any thread count; only the cost fields of the
//! summary (wall time, throughput) measure the new process.

use super::*;
use crate::checkpoint::{ensure, Reader, Writer};

/// The spec as checkpoints identify it: its `Debug` text, which prints every
/// field (floats to the shortest round-trip form, so equal text means equal
/// bits), except `inner_skin`: it changes no result (neighbour module docs,
/// "Inner list"), so a run may resume with another one, and checkpoints
/// from before the field existed keep their fingerprint.
fn fingerprint(spec: &SimulationSpec) -> String {
    format!("{spec:?}").replacen(&format!(", inner_skin: {:?}", spec.inner_skin), "", 1)
}

/// The first field where two spec fingerprints differ, for the message.
fn first_difference(a: &str, b: &str) -> String {
    fn split(s: &str) -> Vec<&str> {
        s.split([',', '{', '}']).map(str::trim).collect()
    }
    for (x, y) in split(a).iter().zip(&split(b)) {
        if x != y {
            return format!("{x} in the checkpoint, {y} now");
        }
    }
    "a different number of fields".to_string()
}

fn put_stress(w: &mut Writer, s: &Stress) {
    let Stress {
        xx,
        yy,
        zz,
        xy,
        xz,
        yz,
    } = *s;
    for v in [xx, yy, zz, xy, xz, yz] {
        w.f64(v);
    }
}

fn get_stress(r: &mut Reader<'_>) -> Result<Stress> {
    Ok(Stress {
        xx: r.f64()?,
        yy: r.f64()?,
        zz: r.f64()?,
        xy: r.f64()?,
        xz: r.f64()?,
        yz: r.f64()?,
    })
}

fn put_sample(w: &mut Writer, s: &Sample) {
    let Sample {
        step,
        time,
        strain,
        kinetic,
        contact,
        contacts,
        coordination,
        mean_overlap_over_d,
        max_overlap_over_d,
        fluctuation_energy,
        ended_contacts,
        ended_contact_steps,
    } = *s;
    w.u64(step);
    w.f64(time);
    w.f64(strain);
    put_stress(w, &kinetic);
    put_stress(w, &contact);
    for v in [
        contacts,
        coordination,
        mean_overlap_over_d,
        max_overlap_over_d,
        fluctuation_energy,
    ] {
        w.f64(v);
    }
    w.u64(ended_contacts);
    w.u64(ended_contact_steps);
}

fn get_sample(r: &mut Reader<'_>) -> Result<Sample> {
    Ok(Sample {
        step: r.u64()?,
        time: r.f64()?,
        strain: r.f64()?,
        kinetic: get_stress(r)?,
        contact: get_stress(r)?,
        contacts: r.f64()?,
        coordination: r.f64()?,
        mean_overlap_over_d: r.f64()?,
        max_overlap_over_d: r.f64()?,
        fluctuation_energy: r.f64()?,
        ended_contacts: r.u64()?,
        ended_contact_steps: r.u64()?,
    })
}

fn put_packing(w: &mut Writer, p: &PackingReport) {
    let PackingReport {
        n_particles,
        solid_fraction,
        diameter_scale,
        iterations,
        relaxed,
        contacts,
        mean_overlap_over_d,
        max_overlap_over_d,
    } = *p;
    w.len(n_particles);
    w.f64(solid_fraction);
    w.f64(diameter_scale);
    w.u64(iterations);
    w.bool(relaxed);
    w.len(contacts);
    w.f64(mean_overlap_over_d);
    w.f64(max_overlap_over_d);
}

fn get_packing(r: &mut Reader<'_>) -> Result<PackingReport> {
    Ok(PackingReport {
        n_particles: r.u64()? as usize,
        solid_fraction: r.f64()?,
        diameter_scale: r.f64()?,
        iterations: r.u64()?,
        relaxed: r.bool()?,
        contacts: r.u64()? as usize,
        mean_overlap_over_d: r.f64()?,
        max_overlap_over_d: r.f64()?,
    })
}

impl Simulation {
    /// The full state as checkpoint bytes (format: [`crate::checkpoint`]);
    /// [`Simulation::resume`] continues from them to the bit. Size:
    /// `188 + 41 Z` bytes per particle (Z listed pairs per particle, about 5
    /// at phi = 0.6 with the default skin) plus 176 bytes per sample.
    pub fn checkpoint(&self) -> Vec<u8> {
        // Every field named, so a new one cannot be forgotten here.
        let Simulation {
            spec,
            run: _,
            particles,
            domain,
            nl,
            xr,
            vel,
            acc,
            mass: _,
            inv_mass: _,
            perm,
            r_min: _,
            f_pair,
            force: _,
            force_zero: _,
            touch: _,
            touch_list: _,
            halo: _,
            balance: _,
            shift: _,
            build_step,
            skin_tuner,
            drift_stats: _,
            pair_stats: _,
            contact_sums,
            step,
            samples,
            ended,
            packing,
            wall_seconds,
            threads,
        } = self;
        let mut w = Writer::new();
        w.str(&fingerprint(spec));
        w.u64(*step);
        w.u64(*build_step);
        w.f64(domain.offset());
        w.f64(*wall_seconds);
        w.len(*threads);
        let Particles {
            position,
            velocity,
            acceleration,
            radius,
            mass: _,
            inv_mass: _,
        } = particles;
        w.f64s(position);
        w.f64s(velocity);
        w.f64s(acceleration);
        w.f64_vec(radius);
        w.f64s(xr);
        w.f64s(vel);
        w.f64s(acc);
        w.u32_vec(perm);
        // The adaptive skin: the list's current skin, then the trial state.
        let SkinTuner {
            grow,
            builds,
            steps,
            pair_steps,
            prev_cost,
        } = *skin_tuner;
        w.f64(nl.skin());
        w.bool(grow);
        w.u64(builds);
        w.u64(steps);
        w.u64(pair_steps);
        w.f64(prev_cost);
        nl.save_state(&mut w);
        // The last step's pair forces: read only by `contacts()` before the
        // next step, saved so that it answers the same after a resume.
        // Aligned with the saved (outer) list: zero for the pairs outside the
        // inner list (out of reach).
        match nl.inner_map() {
            Some(of) => {
                let mut full = vec![[0.0; 3]; nl.outer_pairs()];
                for (&o, f) in of.iter().zip(f_pair) {
                    full[o as usize] = *f;
                }
                w.f64s(&full);
            }
            None => w.f64s(f_pair),
        }
        let ContactAccumulator {
            steps,
            contacts,
            overlap_sum,
            overlap_max,
            virial,
        } = *contact_sums;
        w.u64(steps);
        w.u64(contacts);
        w.f64(overlap_sum);
        w.f64(overlap_max);
        w.f64s(&virial);
        w.u64(ended.count);
        w.u64(ended.steps);
        w.len(samples.len());
        for s in samples {
            put_sample(&mut w, s);
        }
        put_packing(&mut w, packing);
        w.finish()
    }

    /// Continue a run from [`Simulation::checkpoint`] bytes. `spec` must be
    /// the spec of the run that wrote them (every field equal to the bit);
    /// no packing is generated. Fails with [`Error::BadCheckpoint`] on a
    /// truncated or corrupted file, another format or granflow version, a
    /// different spec, or contents inconsistent with the spec.
    pub fn resume(spec: SimulationSpec, bytes: &[u8]) -> Result<Simulation> {
        let run = spec.validate()?;
        let mut r = Reader::open(bytes)?;
        let stored = r.str()?;
        let now = fingerprint(&spec);
        if stored != now {
            return Err(Error::BadCheckpoint(format!(
                "written for a different case ({})",
                first_difference(stored, &now)
            )));
        }
        let n = run.n_particles;
        let step = r.u64()?;
        let build_step = r.u64()?;
        ensure(
            build_step <= step,
            "the last build is after the current step",
        )?;
        let offset = r.f64()?;
        let wall_seconds = r.f64()?;
        let threads = r.u64()? as usize;
        let position = r.f64s::<3>()?;
        let velocity = r.f64s::<3>()?;
        let acceleration = r.f64s::<3>()?;
        let radius = r.f64_vec()?;
        for (len, what) in [
            (position.len(), "positions"),
            (velocity.len(), "velocities"),
            (acceleration.len(), "accelerations"),
            (radius.len(), "radii"),
        ] {
            ensure(len == n, &format!("{len} {what} for {n} particles"))?;
        }
        ensure(
            radius.iter().all(|r| r.is_finite() && *r > 0.0),
            "a radius is not a positive number",
        )?;
        let mut particles = Particles::new(position, radius, spec.density);
        particles.velocity = velocity;
        particles.acceleration = acceleration;
        let xr = r.f64s::<4>()?;
        let vel = r.f64s::<3>()?;
        let acc = r.f64s::<3>()?;
        let perm = r.u32_vec()?;
        ensure(
            xr.len() == n && vel.len() == n && acc.len() == n && perm.len() == n,
            "the working arrays do not match the particle count",
        )?;
        let mut seen = vec![false; n];
        for &o in &perm {
            let o = o as usize;
            ensure(o < n && !seen[o], "the particle order is not a permutation")?;
            seen[o] = true;
        }
        ensure(
            xr.iter()
                .zip(&perm)
                .all(|(x, &o)| x[3].to_bits() == particles.radius[o as usize].to_bits()),
            "the working radii do not match the particles",
        )?;
        let mut domain = LeesEdwards::new(run.box_length, run.shear_rate_per_s)?;
        domain.set_offset(offset);
        let (r_min, r_max) = radius_range(&particles.radius);
        let skin = r.f64()?;
        let skin_tuner = SkinTuner {
            grow: r.bool()?,
            builds: r.u64()?,
            steps: r.u64()?,
            pair_steps: r.u64()?,
            prev_cost: r.f64()?,
        };
        ensure(
            skin.is_finite()
                && skin > 0.0
                && (spec.adaptive_skin || skin == spec.skin * run.mean_diameter),
            "the neighbour skin does not match the case",
        )?;
        let mut nl = NeighborList::new(n, r_max, skin, &domain, spec.track_contact_durations)
            .map_err(|_| Error::BadCheckpoint("the neighbour skin does not fit the box".into()))?;
        nl.load_state(&mut r, step)?;
        nl.set_inner_skin(spec.inner_skin.map(|s| s * run.mean_diameter));
        let f_pair = r.f64s::<3>()?;
        ensure(
            f_pair.len() == nl.pairs().len(),
            "the pair forces do not match the pairs",
        )?;
        let contact_sums = ContactAccumulator {
            steps: r.u64()?,
            contacts: r.u64()?,
            overlap_sum: r.f64()?,
            overlap_max: r.f64()?,
            virial: {
                let v = r.f64s::<3>()?;
                ensure(v.len() == 3, "the virial is not 3 x 3")?;
                [v[0], v[1], v[2]]
            },
        };
        let ended = Ended {
            count: r.u64()?,
            steps: r.u64()?,
        };
        let n_samples = r.len(1)?;
        let samples = (0..n_samples)
            .map(|_| get_sample(&mut r))
            .collect::<Result<Vec<_>>>()?;
        ensure(
            samples.last().is_none_or(|s| s.step <= step),
            "a sample is after the current step",
        )?;
        let packing = get_packing(&mut r)?;
        r.finish()?;
        let mass = perm.iter().map(|&o| particles.mass[o as usize]).collect();
        let inv_mass = perm
            .iter()
            .map(|&o| particles.inv_mass[o as usize])
            .collect();
        let chunks = n.div_ceil(PARTICLE_CHUNK);
        let force = vec![[0.0; 3]; n];
        let mut sim = Simulation {
            spec,
            run,
            particles,
            domain,
            nl,
            xr,
            vel,
            acc,
            mass,
            inv_mass,
            perm,
            r_min,
            f_pair,
            force,
            force_zero: false,
            touch: Vec::new(),
            touch_list: None,
            halo: Vec::new(),
            balance: Balance::new(n),
            shift: [[0.0; 4]; IMAGE_TABLE],
            build_step,
            skin_tuner,
            drift_stats: vec![DriftStats::default(); chunks],
            pair_stats: vec![PairStats::default(); chunks.max(1)],
            contact_sums,
            step,
            samples,
            ended,
            packing,
            wall_seconds,
            threads,
        };
        sim.update_shifts();
        // The inner list from the restored (outer) one, and the stored pair
        // forces carried over to it.
        sim.nl.split_inner(&sim.xr, &sim.vel, &sim.shift, false);
        if let Some(of) = sim.nl.inner_map() {
            sim.f_pair = of.iter().map(|&o| sim.f_pair[o as usize]).collect();
        }
        Ok(sim)
    }
}
