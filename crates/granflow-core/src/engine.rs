//! The sheared-box DEM engine: simple shear of polydisperse frictionless
//! spheres in a Lees–Edwards periodic box (DESIGN.md §1.4–1.5; Ji & Shen 2006,
//! section "Granular flow dynamics").
//!
//! # One step (velocity Verlet, [`crate::integrate`])
//! ```text
//! v(n+1/2) = v(n) + a(n) dt/2 ;  x(n+1) = x(n) + v(n+1/2) dt ;  periodize (LE shift, velocity jump)
//! [rebuild the Verlet list if the displacement bound exceeds the skin]
//! F(n+1) = sum over listed pairs of F(x_ij, xdot_ij) n_ij, xdot from v(n+1/2)
//! v(n+1) = v(n+1/2) + F(n+1)/m dt/2
//! ```
//! The mean flow lives in the particle velocities (no SLLOD term), as LAMMPS
//! `fix deform ... remap v` does; the image offset is `delta = gdot Ly t`.
//!
//! # Parallel determinism
//! The Verlet list is a half list (`i < j`, rows sorted by j) over particles
//! numbered in cell order, and the force on every particle is summed in one
//! entry of one array, in pair order. The particles are cut into force
//! blocks of [`SimulationSpec::force_block_particles`] consecutive
//! particles (a fixed size, never derived from the thread count): a pair is
//! *direct* when j lies in i's block or the next ([`direct_end`]), and a
//! *halo* pair otherwise (the periodic and Lees–Edwards images across the
//! slowest index of the cell order). The pair loop scatters each force as
//! it goes, in pair order: `+F` to i and, for a direct pair, `-F` to j; a
//! halo pair leaves the entry `(j, F)` in a bucket, subtracted from j after
//! the loop, in pair order. So the force on particle k is, every sum in
//! pair order,
//! ```text
//! (0 + sum_{direct p: k first} F_p - sum_{direct p: k second} F_p) - sum_{halo p: k second} F_p
//! ```
//! (the first sum interleaved with the second as the pairs come). On T
//! threads the rows are cut into [`RANGES_PER_THREAD`] T ranges of whole
//! chunks with about as much work each ([`row_ranges`], "Balance" below;
//! rayon runs them). A range skips the j side of a direct pair whose j
//! lies past its end; the range that holds j computes those pairs again
//! first, in pair order (its *incoming* pass over the rows of the block
//! before its start, [`incoming_pairs`]: 1.2 % of the listed pairs per
//! range boundary at 1e5 grains), then its own rows. A pair force is the
//! same bits wherever it is computed, so every particle receives the same
//! terms in the same order for any number of threads: the cut moves
//! only work. The halo buckets are kept per range and target block and
//! applied range after range, pair order again. Every floating-point
//! operation therefore happens in the same order for any number of
//! threads: rayon only distributes whole ranges (pair forces, gather, kick
//! and drift), and the statistics of fixed chunks of [`PARTICLE_CHUNK`]
//! particles (virial, overlaps, counts, largest displacement) are reduced
//! in chunk order. Each pair force is computed once on one thread (half
//! list), and once more at a range boundary. The fused particle pass of a
//! step (gather, kicks, drift) sets every force entry it reads to +0.0, so
//! the next pair loop accumulates into a cleared array without a clearing
//! pass of its own (after any other pass it clears the array first). The
//! pair forces themselves are stored only on the last evaluation of a
//! [`Simulation::step`] call (for [`Simulation::contacts`]).
//!
//! The pair loop works in blocks of `PAIR_BLOCK` pairs: a branch-free
//! within-reach test compacts the pairs that touch (`simd.rs`: AVX2
//! when the CPU has it, same bits), then the forces of those pairs only.
//! Pass 2 sums the stress and overlap statistics of a chunk of
//! [`PARTICLE_CHUNK`] rows in four lanes (the k-th pair within reach of the
//! chunk into lane `k % 4`, added `(l0 + l1) + (l2 + l3)` at the end;
//! `simd::PairSums`; pass 2 takes whole quads until the chunk's last pair
//! block), with and without AVX2, so the measured virial is the same bits on
//! every CPU and thread count, and with or without the inner list
//! ([`crate::neighbor`], "Inner list"); it differs from a single running sum
//! by round-off only.
//!
//! # Spatial sorting
//! At every neighbour-list build the working arrays (positions, velocities,
//! accelerations, masses) are renumbered in the cell order of the linked
//! cells, so that the neighbours of a row are near in memory at any N and
//! the build skips whole cells of lower index. `perm` maps working indices
//! to the original particle ids: every public accessor (positions,
//! velocities, accelerations, contacts, errors naming particles) is in the
//! original order, and contact birth steps are renumbered with their pairs
//! ([`NeighborList`](crate::neighbor::NeighborList) `renumber`). The order is
//! a stable counting sort (the cells found on the pool, the counts and the
//! placement serial), the same for any number of threads.
//!
//! # Sweep directions
//! The pair loop sweeps the particles forward (rows in pair order, which
//! fixes every sum above); the particle passes sweep them backward (last
//! range, last chunk and last particle first). Each pass then starts
//! where the one before ended, on the lines still in cache, where two
//! sweeps in one direction over a step larger than the cache would each
//! find the other's start evicted (1e5 grains: 26 % fewer simulated memory
//! misses and about 5 % less time on one thread; docs/performance.md,
//! round 15). The particle updates are independent of each other and their
//! statistics are reduced in chunk order: the same bits either way.
//!
//! # Contact durations
//! With [`SimulationSpec::track_contact_durations`] every listed pair
//! keeps the step its contact began ([`NO_CONTACT`] if none) and a byte
//! saying whether it has one ([`Births`]). Each block of the pair loop
//! compares its within-reach marks with those bytes eight pairs at a time
//! and visits only the pairs whose contact began or ended
//! ([`contact_births`]); an ended contact adds its duration to the chunk's
//! statistics. The births move with their pairs at every list change
//! ([`NeighborList`](crate::neighbor::NeighborList) `renumber`, the inner
//! filter), and the bytes are made again from them.
//!
//! # Balance
//! The pair loop's ranges are cut again whenever the list changes (a
//! build or an inner filter, about every ten steps at 1e5 grains;
//! [`Balance::recut`]), each with as many listed pairs plus, after the
//! first, its incoming pairs (as many as the last cut's ranges had on
//! average). Each range collects its own incoming pairs after a cut, on
//! its thread ([`collect_incoming`]). The particle passes, whose work is
//! per grain, are cut into as many ranges of as many grains
//! ([`grain_ranges`]): the rows of the first grains list the pairs across
//! the periodic image of the slowest index, so a cut by pairs leaves the
//! last range about 4 % more grains at 1e5, and its thread the particle
//! pass's wait (docs/performance.md, round 20). How the work is shared
//! never changes a bit (above); only how long the threads wait for each
//! other. A cut by
//! the measured time of each range, and particle passes split finer so
//! that the threads could steal parts of ranges, halved the time a thread
//! waits but not the step's (docs/performance.md, round 17): two threads
//! share one memory path, and a thread that waits leaves it to the other.
//!
//! # Adaptive skin
//! The skin trades listed pairs (each tested every step) against builds.
//! Per particle-step the work is, in units of one within-reach test,
//! `C = p + B / tau`: `p` listed pairs per particle, `tau` steps between
//! builds, `B` = [`BUILD_COST_IN_PAIR_TESTS`] the cost of a build per
//! particle (measured on the paper's scene, docs/performance.md). With
//! [`SimulationSpec::adaptive_skin`] the engine measures `C` over trials of
//! [`SKIN_TRIAL_BUILDS`] builds and walks the skin by a factor
//! [`SKIN_STEP`] in the direction that lowered `C` (reversing when it
//! rose), within [`SKIN_MIN_OVER_D`]..[`SKIN_MAX_OVER_D`] D and the box
//! limit; `skin` is the start. `C` is computed from integer counts, so the
//! skin sequence, and with it every result, is the same for any number of
//! threads and across a checkpoint. The physics does not depend on the
//! skin (every pair within reach is listed for any skin); the bits do,
//! through the spatial renumbering at each build.
//!
//! # Safety checks
//! A non-finite position or velocity, or an overlap above
//! [`SimulationSpec::max_overlap_over_radius`] (default
//! [`MAX_OVERLAP_OVER_RADIUS`]) of the smaller radius, stops the run with
//! [`Error::NoConvergence`] naming the step, strain, particles and overlap.
//! Both checks are per chunk on the common path (a sum of the drifted
//! coordinates must stay finite; the chunk's largest overlap must stay below
//! the limit for the smallest radius) and search the chunk only when they fail.
//!
//! # Time step and its stability limit
//! See [`TimeStep`] for the choices. [`SimulationSpec::validate`] rejects a
//! `dt` above `t_s / STABILITY_FRACTION` with `t_s = pi sqrt(m_min / k_eff)`
//! the undamped contact time of the two smallest grains with the law's
//! stiffness `k_eff = alpha K x_s^(alpha-1)` at the overlap
//! `x_s = STABILITY_OVERLAP_OVER_D * D` (0.1 D: jammed states at phi = 0.65
//! reach maximum overlaps of a few per cent of D), or with a damping
//! rate `C x_s^beta dt / m_min > 1`. Velocity Verlet on one oscillator is
//! stable for `omega dt < 2`, i.e. `dt < 0.64 t_s`; the factor 5 leaves room
//! for the stiffer collective modes of a particle with several contacts
//! (Gershgorin: `omega_max <= sqrt(z) omega_pair`, `z <= 6` on average).

use std::ops::ControlFlow;
use std::time::Instant;

use rayon::prelude::*;

use crate::calibrate;
use crate::contact::{material, Law, NormalLaw, Tension};
use crate::domain::LeesEdwards;
use crate::error::{Error, Result};
use crate::measure::{self, Estimate, Sample, Stress};
use crate::neighbor::{Ended, ImageCode, NeighborList, IMAGE_CODES, NO_CONTACT};
use crate::particles::Particles;
use crate::scene::{self, PackingOptions, PackingReport, Rng, SizeDistribution};
use crate::simd;

mod checkpoint;

/// Length of the image shift table (a power of two >= [`IMAGE_CODES`], so
/// that a masked code needs no bounds check).
pub(crate) const IMAGE_TABLE: usize = 64;

/// Particles per statistics chunk (fixed, so results do not depend on threads).
pub const PARTICLE_CHUNK: usize = 128;
/// Default of [`SimulationSpec::force_block_particles`]: particles per force
/// block (module docs, "Parallel determinism"). At 1e5 particles that is 25
/// blocks of about 1.4 cell planes: every pair but those across the
/// slowest index's periodic image (a few per cent) is direct, and a range
/// boundary recomputes about 4,100 of the 344,000 listed pairs (1.2 %).
pub const FORCE_BLOCK_PARTICLES: usize = 4096;
/// Ranges of rows per thread of a parallel step (module docs, "Parallel
/// determinism"). Every range boundary costs an incoming pass (about 1.2 %
/// of the listed pairs at 1e5 grains); a second range per thread would let
/// a thread that finishes first take a range still waiting (rayon's work
/// stealing), but that bought nothing here: at 1e5 on two threads one range
/// per thread ran 1.4–2.6 % faster than two on a quiet host, and no slower
/// with another process taking 20 % or 50 % of one CPU (separate
/// processes, alternated; docs/performance.md, round 20).
pub const RANGES_PER_THREAD: usize = 1;
/// Fewest particles for which a step uses several threads: below, the
/// pool's overhead dominates the work of a range (measured on 2 cores with
/// round 5's force blocks: 2 threads 1.02x one thread at 1e4; 1.46x at 3e4;
/// 1.6-1.85x at 1e5; docs/performance.md, round 5).
pub const PARALLEL_MIN_PARTICLES: usize = 20_000;
/// Adaptive skin: builds per trial of one skin value.
pub const SKIN_TRIAL_BUILDS: u64 = 4;
/// Adaptive skin: factor between successive skin values.
pub const SKIN_STEP: f64 = 1.1;
/// Adaptive skin: smallest skin over D.
pub const SKIN_MIN_OVER_D: f64 = 0.05;
/// Adaptive skin: largest skin over D (also limited by the box).
pub const SKIN_MAX_OVER_D: f64 = 1.0;
/// Adaptive skin: the cost of building the list for one particle in units
/// of one within-reach test of a listed pair (measured, docs/performance.md).
pub const BUILD_COST_IN_PAIR_TESTS: f64 = 120.0;
/// Default inner list skin over D ([`SimulationSpec::inner_skin`]): about
/// 30 % fewer pairs tested per step than the 0.2 D skin in the paper's
/// scene, filtered every 13 steps at S = 0.01 (docs/performance.md, round 9).
pub const INNER_SKIN_OVER_D: f64 = 0.05;
/// Default of [`SimulationSpec::max_overlap_over_radius`]: a run stops when
/// an overlap exceeds this fraction of the smaller radius.
pub const MAX_OVERLAP_OVER_RADIUS: f64 = 0.5;
/// Overlap (fraction of D) at which the stability limit of `dt` is evaluated.
pub const STABILITY_OVERLAP_OVER_D: f64 = 0.1;
/// `dt` must not exceed the stability contact time divided by this.
pub const STABILITY_FRACTION: f64 = 5.0;
/// Impact velocity (m/s) of the paper's Table 1, used to define the
/// restitution of a non-linear law's linear-equivalent contact time.
pub const REFERENCE_IMPACT_VELOCITY: f64 = 0.6;

/// How the time step is chosen (DESIGN.md §1.3).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeStep {
    /// A fixed step in seconds.
    Seconds(f64),
    /// `dt = t_c^L / fraction` with `t_c^L = pi / (omega_0 sqrt(1 - zeta^2))`
    /// the binary contact time of the linear-equivalent law for the mean pair
    /// (paper: fraction 50, the same dt for all three laws):
    /// * law `linear`, `restitution: None`: the law's own K and C;
    /// * otherwise K = `reference_stiffness` and C from Eqs. 2–3 for the
    ///   restitution given, or (None) for the restitution of the actual law
    ///   for the mean pair at [`REFERENCE_IMPACT_VELOCITY`].
    LinearContactFraction {
        /// `t_c / dt`, > 0.
        fraction: f64,
        /// Restitution of the linear-equivalent law.
        restitution: Option<f64>,
    },
    /// `dt = t_c / fraction` with `t_c` the contact time of the law in use for
    /// the mean pair at `impact_velocity` (m/s; None: `gdot D`), from the
    /// adaptive collision solver.
    LawContactFraction {
        /// `t_c / dt`, > 0.
        fraction: f64,
        /// Impact velocity (m/s).
        impact_velocity: Option<f64>,
    },
}

/// Everything that defines a sheared-box run, in core types (SI units).
#[derive(Debug, Clone, PartialEq)]
pub struct SimulationSpec {
    /// Grain diameter distribution; its mean is the unit D.
    pub diameter: SizeDistribution,
    /// Grain density rho (kg/m^3).
    pub density: f64,
    /// Normal contact law (constant K and C for every pair, as in the paper).
    pub law: Law,
    /// Force reversal allowed (paper) or clamped.
    pub tension: Tension,
    /// Box sides in mean diameters `[nx, ny, nz]` (x flow, y gradient, z neutral).
    pub box_size: [f64; 3],
    /// Solid fraction phi in (0, 0.74).
    pub solid_fraction: f64,
    /// Dimensionless shear rate `S = gdot sqrt(rho D^3 / K_ref)`, >= 0.
    pub shear_rate: f64,
    /// Reference stiffness K_ref (N/m) of S (paper: 1e4 for all laws).
    pub reference_stiffness: f64,
    /// Time step.
    pub dt: TimeStep,
    /// Target strain of [`Simulation::run`] (paper: 50).
    pub strain: f64,
    /// Seed of the packing and velocity fluctuations.
    pub seed: u64,
    /// Steps between samples of the time series.
    pub sample_interval: u64,
    /// Track contact birth steps to measure contact durations.
    pub track_contact_durations: bool,
    /// Verlet skin as a fraction of D (with `adaptive_skin`, its start value).
    pub skin: f64,
    /// Inner list skin as a fraction of D ([`crate::neighbor`], "Inner
    /// list"; default [`INNER_SKIN_OVER_D`]), used while below the skin and
    /// while it pays ([`crate::neighbor::INNER_MIN_STEPS`]); None for a
    /// single list. Only the work per step depends on it: every result is
    /// the same bits.
    pub inner_skin: Option<f64>,
    /// Tune the skin during the run for the fewest operations per step
    /// (module docs, "Adaptive skin"); results stay deterministic.
    pub adaptive_skin: bool,
    /// Fewest particles for which a step uses the rayon pool (default
    /// [`PARALLEL_MIN_PARTICLES`]); the results are the same bits either
    /// way, only the speed differs.
    pub parallel_min_particles: usize,
    /// Particles per force block (module docs, "Parallel determinism"), a
    /// positive multiple of [`PARTICLE_CHUNK`] (default
    /// [`FORCE_BLOCK_PARTICLES`]). It decides which pair forces reach their
    /// second grain after the pair loop (halo pairs) instead of during it,
    /// so it changes the last bits of a run with more particles than one
    /// block (never the physics), and it does not depend on the thread
    /// count.
    pub force_block_particles: usize,
    /// Initial velocity fluctuation: standard deviation per component in
    /// units of `gdot D`.
    pub fluctuation: f64,
    /// Packing generator settings.
    pub packing: PackingOptions,
    /// Safety limit: the run stops when an overlap exceeds this fraction of
    /// the smaller radius, in (0, 1] (default [`MAX_OVERLAP_OVER_RADIUS`]).
    /// Soft contacts at high shear rates (the paper's S = 10^-0.5 with the
    /// linear law) reach overlaps above R/2; raising the limit accepts them.
    pub max_overlap_over_radius: f64,
}

impl SimulationSpec {
    /// The paper's scene with `law`: D = 1 cm uniform in [0.9 D, 1.1 D],
    /// rho = 1000 kg/m^3, box 10 D, phi = 0.6, S = 0.01, K_ref = 1e4 N/m,
    /// dt = t_c^L / 50, strain 50, contact durations tracked, adaptive skin
    /// from 0.2 D, initial fluctuations 0.1 gdot D, a sample every 100 steps.
    pub fn paper(law: Law) -> Self {
        SimulationSpec {
            diameter: SizeDistribution::paper(0.01),
            density: 1000.0,
            law,
            tension: Tension::Allowed,
            box_size: [10.0; 3],
            solid_fraction: 0.6,
            shear_rate: 0.01,
            reference_stiffness: 1.0e4,
            dt: TimeStep::LinearContactFraction {
                fraction: 50.0,
                restitution: None,
            },
            strain: 50.0,
            seed: 1,
            sample_interval: 100,
            track_contact_durations: true,
            skin: 0.2,
            inner_skin: Some(INNER_SKIN_OVER_D),
            adaptive_skin: true,
            parallel_min_particles: PARALLEL_MIN_PARTICLES,
            force_block_particles: FORCE_BLOCK_PARTICLES,
            fluctuation: 0.1,
            packing: PackingOptions::default(),
            max_overlap_over_radius: MAX_OVERLAP_OVER_RADIUS,
        }
    }

    /// Check every field and derive the run parameters; errors name the field.
    pub fn validate(&self) -> Result<RunParameters> {
        use crate::error::{non_negative, positive};
        self.diameter.validate()?;
        let rho = positive("density", self.density)?;
        let k_ref = positive("reference_stiffness", self.reference_stiffness)?;
        let phi = self.solid_fraction;
        if !(phi.is_finite() && phi > 0.0 && phi < 0.74) {
            return Err(Error::invalid(
                "solid_fraction",
                phi,
                "a solid fraction in (0, 0.74)",
            ));
        }
        let s = non_negative("shear_rate", self.shear_rate)?;
        non_negative("strain", self.strain)?;
        if self.sample_interval == 0 {
            return Err(Error::invalid("sample_interval", 0.0, "at least 1 step"));
        }
        if !(self.skin.is_finite() && self.skin > 0.0 && self.skin <= 1.0) {
            return Err(Error::invalid(
                "skin",
                self.skin,
                "a fraction of D in (0, 1]",
            ));
        }
        if let Some(s) = self.inner_skin {
            if !(s.is_finite() && s > 0.0 && s <= 1.0) {
                return Err(Error::invalid("inner_skin", s, "a fraction of D in (0, 1]"));
            }
        }
        let b = self.force_block_particles;
        if b == 0 || b % PARTICLE_CHUNK != 0 {
            return Err(Error::invalid(
                "force_block_particles",
                b as f64,
                "a positive multiple of 128 (PARTICLE_CHUNK)",
            ));
        }
        non_negative("fluctuation", self.fluctuation)?;
        let x_lim = self.max_overlap_over_radius;
        if !(x_lim.is_finite() && x_lim > 0.0 && x_lim <= 1.0) {
            return Err(Error::invalid(
                "max_overlap_over_radius",
                x_lim,
                "a fraction of the smaller radius in (0, 1]",
            ));
        }
        if !(self.packing.overlap_tolerance.is_finite() && self.packing.overlap_tolerance > 0.0) {
            return Err(Error::invalid(
                "packing.overlap_tolerance",
                self.packing.overlap_tolerance,
                "a fraction of D > 0",
            ));
        }
        let d = self.diameter.mean();
        let d_max = self.diameter.max();
        let min_side = 2.0 * (d_max + self.skin * d) / d;
        for &b in &self.box_size {
            if !(b.is_finite() && b >= min_side) {
                return Err(Error::InvalidParameter {
                    name: "box_size",
                    value: format!("{:?}", self.box_size),
                    allowed: "sides (in mean diameters) of at least 2 (D_max/D + skin)",
                });
            }
        }
        let box_length = [
            self.box_size[0] * d,
            self.box_size[1] * d,
            self.box_size[2] * d,
        ];
        let volume = box_length[0] * box_length[1] * box_length[2];
        let grain_volume = std::f64::consts::PI / 6.0 * self.diameter.mean_cube();
        let n = (phi * volume / grain_volume).round();
        if !(2.0..1.0e9).contains(&n) {
            return Err(Error::InvalidParameter {
                name: "box_size",
                value: format!("{:?} ({} particles)", self.box_size, n),
                allowed: "a box holding between 2 and 1e9 particles at this solid fraction",
            });
        }
        let n_particles = n as usize;
        let gdot = s * (k_ref / (rho * d * d * d)).sqrt();
        let m_mean = material::sphere_mass(d, rho);
        let m_eff_mean = 0.5 * m_mean;
        let m_eff_min = 0.5 * material::sphere_mass(self.diameter.min(), rho);

        // Linear-equivalent contact time.
        let (k_lin, c_lin) = match (&self.law, self.dt) {
            (
                Law::Linear(l),
                TimeStep::LinearContactFraction {
                    restitution: None, ..
                },
            ) => (l.k, l.c),
            (Law::Linear(l), TimeStep::Seconds(_) | TimeStep::LawContactFraction { .. }) => {
                (l.k, l.c)
            }
            (
                _,
                TimeStep::LinearContactFraction {
                    restitution: Some(e),
                    ..
                },
            ) => {
                if !(e.is_finite() && e > 0.0 && e <= 1.0) {
                    return Err(Error::invalid("restitution", e, "a restitution in (0, 1]"));
                }
                (k_ref, material::linear_damping(e, m_eff_mean, k_ref))
            }
            (law, _) => {
                let e = calibrate::restitution(
                    *law,
                    m_eff_mean,
                    REFERENCE_IMPACT_VELOCITY,
                    self.tension,
                )?;
                if e <= 0.0 {
                    return Err(Error::InvalidParameter {
                        name: "c",
                        value: format!("{}", law.damping()),
                        allowed: "a damping for which the mean pair rebounds at 0.6 m/s",
                    });
                }
                (k_ref, material::linear_damping(e, m_eff_mean, k_ref))
            }
        };
        let t_c_linear = material::linear_contact_time(c_lin, m_eff_mean, k_lin).ok_or(
            Error::InvalidParameter {
                name: "c",
                value: format!("{c_lin}"),
                allowed: "an underdamped linear-equivalent law (zeta < 1)",
            },
        )?;
        let dt = match self.dt {
            TimeStep::Seconds(dt) => positive("dt", dt)?,
            TimeStep::LinearContactFraction { fraction, .. } => {
                t_c_linear / positive("dt", fraction)?
            }
            TimeStep::LawContactFraction {
                fraction,
                impact_velocity,
            } => {
                let v = impact_velocity.unwrap_or(gdot * d);
                if !(v.is_finite() && v > 0.0) {
                    return Err(Error::InvalidParameter {
                        name: "dt",
                        value: format!("impact velocity {v} m/s"),
                        allowed: "an impact velocity > 0 (give one when the shear rate is 0)",
                    });
                }
                calibrate::contact_time(self.law, m_eff_mean, v, self.tension)?
                    / positive("dt", fraction)?
            }
        };
        // Stability limit (module docs).
        let x_s = STABILITY_OVERLAP_OVER_D * d;
        let alpha = self.law.alpha();
        let k_eff = alpha * self.law.stiffness() * x_s.powf(alpha - 1.0);
        let t_s = std::f64::consts::PI * (m_eff_min / k_eff).sqrt();
        let dt_max = t_s / STABILITY_FRACTION;
        let damping_rate = self.law.damping() * x_s.powf(self.law.beta()) / m_eff_min;
        let dt_max = if damping_rate > 0.0 {
            dt_max.min(1.0 / damping_rate)
        } else {
            dt_max
        };
        if !(dt.is_finite() && dt > 0.0 && dt <= dt_max) {
            return Err(Error::InvalidParameter {
                name: "dt",
                value: format!("{dt:e} s"),
                allowed: "a step below the stability limit t_s/5 of the law (see engine docs); smaller dt or larger contact_time_fraction",
            });
        }
        Ok(RunParameters {
            mean_diameter: d,
            shear_rate_per_s: gdot,
            dt,
            dt_stability_limit: dt_max,
            contact_time_linear: t_c_linear,
            n_particles,
            box_length,
            volume,
            mean_pair_effective_mass: m_eff_mean,
        })
    }
}

/// Quantities derived from a [`SimulationSpec`] by [`SimulationSpec::validate`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RunParameters {
    /// Mean diameter D (m).
    pub mean_diameter: f64,
    /// Shear rate gdot (1/s), `S sqrt(K_ref / (rho D^3))`.
    pub shear_rate_per_s: f64,
    /// Time step (s).
    pub dt: f64,
    /// Largest accepted time step (s).
    pub dt_stability_limit: f64,
    /// Binary contact time of the linear-equivalent law for the mean pair (s).
    pub contact_time_linear: f64,
    /// Number of particles, `round(phi V / ((pi/6) E[D^3]))`.
    pub n_particles: usize,
    /// Box side lengths (m).
    pub box_length: [f64; 3],
    /// Box volume (m^3).
    pub volume: f64,
    /// Effective mass of the mean pair (kg).
    pub mean_pair_effective_mass: f64,
}

impl RunParameters {
    /// The step at which the strain `gdot t` reaches `strain`:
    /// `ceil(strain / (gdot dt))`; None without shear or for a negative or
    /// non-finite strain.
    pub fn steps_to_strain(&self, strain: f64) -> Option<u64> {
        let rate = self.shear_rate_per_s * self.dt;
        (rate > 0.0 && strain.is_finite() && strain >= 0.0).then(|| (strain / rate).ceil() as u64)
    }
}

/// One touching pair.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Contact {
    /// First particle (`i < j`).
    pub i: usize,
    /// Second particle.
    pub j: usize,
    /// Overlap `R_i + R_j - |r_ij|` (m).
    pub overlap: f64,
    /// Branch vector `r_i - r_j'` (m) to the minimum image of j.
    pub branch: [f64; 3],
    /// Force on i from j (N); the force on j is its opposite.
    pub force: [f64; 3],
}

/// Energies (J) of the current state.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Energy {
    /// `sum m v^2 / 2`, laboratory frame.
    pub kinetic: f64,
    /// `sum_contacts K x^(alpha+1) / (alpha + 1)`.
    pub elastic: f64,
}

/// Progress report passed to the callback of [`Simulation::run_to_strain`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    /// Steps done.
    pub step: u64,
    /// Strain reached.
    pub strain: f64,
    /// Target strain.
    pub target_strain: f64,
}

/// The law and its parameters, for the summary.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LawParameters {
    /// `linear`, `hertz` or `power`.
    pub name: &'static str,
    /// Stiffness K (N/m^alpha).
    pub k: f64,
    /// Damping C (N s/m^(1+beta)).
    pub c: f64,
    /// Stiffness exponent.
    pub alpha: f64,
    /// Damping exponent.
    pub beta: f64,
    /// `allowed` or `clamped`.
    pub tension: &'static str,
}

/// Steady-state results, inputs and cost of a run (DESIGN.md §2.4), as written
/// to `summary.json`. Stresses are dimensionless, `tau* = tau / (rho D^2 gdot^2)`,
/// in the paper's sign convention ([`crate::measure`]); each is a steady mean
/// with its block-averaging standard error.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Summary {
    /// tau*_xx.
    pub tau_xx: Estimate,
    /// Kinetic part of tau*_xx.
    pub tau_xx_kinetic: Estimate,
    /// Contact part of tau*_xx.
    pub tau_xx_contact: Estimate,
    /// tau*_yy.
    pub tau_yy: Estimate,
    /// Kinetic part of tau*_yy.
    pub tau_yy_kinetic: Estimate,
    /// Contact part of tau*_yy.
    pub tau_yy_contact: Estimate,
    /// tau*_zz.
    pub tau_zz: Estimate,
    /// Kinetic part of tau*_zz.
    pub tau_zz_kinetic: Estimate,
    /// Contact part of tau*_zz.
    pub tau_zz_contact: Estimate,
    /// tau*_xy.
    pub tau_xy: Estimate,
    /// Kinetic part of tau*_xy.
    pub tau_xy_kinetic: Estimate,
    /// Contact part of tau*_xy.
    pub tau_xy_contact: Estimate,
    /// Coordination number `2 contacts / N`.
    pub coordination: Estimate,
    /// Mean duration of contacts completed in the steady window (s); None
    /// unless contact durations were tracked.
    pub contact_duration_s: Option<Estimate>,
    /// The same over the linear binary contact time `contact_time_linear`.
    pub contact_duration_over_tc: Option<Estimate>,
    /// Contacts completed in the steady window.
    pub completed_contacts: u64,
    /// Inertial number `I = sqrt(phi / tau*_yy)`.
    pub inertial_number: Estimate,
    /// Bulk friction `mu = tau_xy / tau_yy` (ratio of means).
    pub bulk_friction: Estimate,
    /// Mean overlap of touching pairs over D.
    pub mean_overlap_over_d: Estimate,
    /// Per-sample maximum overlap over D, averaged over the steady window.
    pub max_overlap_over_d: Estimate,
    /// The paper's deformation estimate `h/D ~ S^2 tau*_yy`.
    pub deformation_estimate: Estimate,
    /// Strain at which the steady window starts (MSER-5 on tau_xy and tau_yy).
    pub steady_start_strain: f64,
    /// Samples in the steady window.
    pub steady_samples: usize,
    /// Samples in the whole series.
    pub samples: usize,
    /// Input: solid fraction.
    pub solid_fraction: f64,
    /// Input: dimensionless shear rate S.
    pub shear_rate: f64,
    /// Shear rate gdot (1/s).
    pub shear_rate_per_s: f64,
    /// Input: the contact law.
    pub law: LawParameters,
    /// Time step (s).
    pub dt: f64,
    /// Linear binary contact time of the mean pair (s).
    pub contact_time_linear: f64,
    /// Number of particles.
    pub n_particles: usize,
    /// Input: seed.
    pub seed: u64,
    /// Box sides (m).
    pub box_length: [f64; 3],
    /// Mean diameter D (m).
    pub mean_diameter: f64,
    /// Input: density (kg/m^3).
    pub density: f64,
    /// Strain reached.
    pub strain: f64,
    /// What the packing generator reached.
    pub packing: PackingReport,
    /// Cost: steps taken.
    pub steps: u64,
    /// Cost: wall-clock seconds spent stepping.
    pub wall_seconds: f64,
    /// Cost: `N steps / wall_seconds`.
    pub particle_steps_per_second: f64,
    /// Cost: rayon threads used.
    pub threads: usize,
    /// Cost: neighbour-list builds.
    pub neighbor_rebuilds: u64,
    /// Cost: the Verlet skin at the end of the run, over D.
    pub skin_over_d: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct DriftStats {
    max_disp: f64,
    /// Bound on the peculiar speeds `|v - u x̂|` of the drift (m/s): the
    /// root of the summed largest squares of the components.
    max_speed: f64,
    bad: Option<usize>,
}

#[derive(Debug, Clone, Copy, Default)]
struct PairStats {
    worst: f64,
    worst_pair: usize,
    ended: u64,
    ended_steps: u64,
    /// Touching pairs and their summed / largest overlap (m).
    contacts: u64,
    overlap_sum: f64,
    overlap_max: f64,
    /// `sum r_ij F_ij` (N m), row-major 3x3, compression positive.
    virial: [[f64; 3]; 3],
}

/// Contact quantities summed over every step since the last sample, so that
/// each sample is a time average over its interval: the collisional stress
/// of a dilute flow (a few contacts at any instant) is then measured from
/// every contact, not from the few that happen to exist at sample times.
#[derive(Debug, Clone, Copy, Default)]
struct ContactAccumulator {
    steps: u64,
    contacts: u64,
    overlap_sum: f64,
    overlap_max: f64,
    virial: [[f64; 3]; 3],
}

impl ContactAccumulator {
    /// Add one step's chunk statistics, in chunk order (deterministic).
    fn add_step(&mut self, chunks: &[PairStats]) {
        self.steps += 1;
        for c in chunks {
            self.contacts += c.contacts;
            self.overlap_sum += c.overlap_sum;
            self.overlap_max = self.overlap_max.max(c.overlap_max);
            for a in 0..3 {
                for b in 0..3 {
                    self.virial[a][b] += c.virial[a][b];
                }
            }
        }
    }
}

/// State of the adaptive skin (module docs, "Adaptive skin"): the current
/// trial's counts and the cost of the previous trial.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SkinTuner {
    /// The direction of the next change: grow (else shrink).
    grow: bool,
    /// Builds, steps and listed-pair steps of the current trial.
    builds: u64,
    steps: u64,
    pair_steps: u64,
    /// Cost per particle-step of the previous trial (NaN before the first).
    prev_cost: f64,
}

impl SkinTuner {
    fn new() -> Self {
        SkinTuner {
            grow: true,
            builds: 0,
            steps: 0,
            pair_steps: 0,
            prev_cost: f64::NAN,
        }
    }

    /// Account for a build interval of `steps` steps with `pairs` listed
    /// pairs; at the end of a trial, the next skin (m) from the current
    /// one, else None. Integer counts only: the same for any thread count.
    fn next_skin(
        &mut self,
        steps: u64,
        pairs: usize,
        n: usize,
        skin: f64,
        lo: f64,
        hi: f64,
    ) -> Option<f64> {
        self.builds += 1;
        self.steps += steps;
        self.pair_steps += pairs as u64 * steps;
        if self.builds < SKIN_TRIAL_BUILDS {
            return None;
        }
        let n = n as f64;
        let cost = (self.pair_steps as f64 + BUILD_COST_IN_PAIR_TESTS * n * self.builds as f64)
            / (n * self.steps as f64);
        if cost > self.prev_cost {
            self.grow = !self.grow;
        }
        self.prev_cost = cost;
        (self.builds, self.steps, self.pair_steps) = (0, 0, 0);
        let next = if self.grow {
            skin * SKIN_STEP
        } else {
            skin / SKIN_STEP
        };
        Some(next.clamp(lo, hi))
    }
}

/// Everything the pair kernel reads (module docs, "One step").
struct PairCtx<'a, L> {
    clamped: bool,
    /// The whole list, the particles (unwrapped `[x, y, z, R]`, one 32-byte
    /// load each; velocities) and the image shift table
    /// `[S_x, S_y, S_z, k gdot Ly]`, the indices checked against the
    /// particles (`simd::PairList::input`).
    input: simd::PairInput<'a, L>,
    row_start: &'a [u32],
    step: u64,
    /// Smallest radius (m): a chunk whose largest overlap stays below
    /// `max_overlap r_min` needs no per-pair safety check.
    r_min: f64,
    /// Overlap limit over the smaller radius (the spec's
    /// `max_overlap_over_radius`).
    max_overlap: f64,
    /// Use the AVX2 within-reach test ([`crate::simd`]; same bits).
    simd: bool,
    /// Store each pair force in `f_pair`: only on the last evaluation of a
    /// call (for [`Simulation::contacts`]), which halves the memory traffic
    /// of the pair loop at large N.
    store: bool,
    /// Particles per force block.
    block: usize,
    /// The ranges were cut again: each collects its incoming pairs
    /// ([`collect_incoming`]) before its incoming pass.
    collect: bool,
    /// Clear the force array before the pair loop: false when the fused
    /// particle pass left it zero (`Simulation::force_zero`).
    clear: bool,
}

/// The force of a halo pair on its second particle `k`, two or more force
/// blocks after the first (module docs, "Parallel determinism"):
/// subtracted from `k` after the pair loop ([`apply_halo`]).
#[derive(Debug, Clone, Copy)]
struct Halo {
    k: u32,
    f: [f64; 3],
}

/// Listed pairs filtered per block of [`pair_rows`]: the within-reach test
/// runs branch-free over a block, then the force loop visits only the pairs
/// within reach (a third of the listed pairs in the paper's dense flow), so
/// the unpredictable "touching?" branch of a fused loop disappears.
pub(crate) const PAIR_BLOCK: usize = 256;

/// Pass 2 of [`pair_rows`] after the force of a pair within reach is known
/// ([`simd::pair_forces`], which also sums the stress and overlaps): scatter
/// it, store it if asked, and follow the contact's birth.
/// With `STORE` every pair force is also written to `f_pair` (a constant,
/// so the common evaluations test nothing per pair).
struct Scatter<'a, const TRACK: bool, const CLAMP: bool, const BLOCKED: bool, const STORE: bool> {
    /// First particle of the range (`force[0]` is its force); particles
    /// per force block; the end of the direct pairs of these rows
    /// ([`direct_end`]).
    base: usize,
    block: usize,
    direct_end: usize,
    step: u64,
    force: &'a mut [[f64; 3]],
    halo: &'a mut [Vec<Halo>],
    f_pair: &'a mut [[f64; 3]],
    births: Births<'a>,
    /// Contacts ended (with `TRACK`).
    ended: u64,
    ended_steps: u64,
}

impl<const TRACK: bool, const CLAMP: bool, const BLOCKED: bool, const STORE: bool> simd::PairSink
    for Scatter<'_, TRACK, CLAMP, BLOCKED, STORE>
{
    /// With several force blocks or ranges (N above a block, where the
    /// arrays outgrow the caches).
    const PREFETCH: bool = BLOCKED;

    #[inline(always)]
    fn prefetch(&self, [_, j]: [u32; 2]) {
        // (Out of this block's slice for a halo pair: a hint only.)
        simd::prefetch(
            self.force
                .as_ptr()
                .wrapping_add((j as usize).wrapping_sub(self.base)),
        );
    }

    #[inline(always)]
    fn apply(&mut self, q: usize, [i, j]: [u32; 2], frc: [f64; 4]) {
        let (i, j) = (i as usize, j as usize);
        let (f, raw) = ([frc[0], frc[1], frc[2]], frc[3]);
        let force = &mut *self.force;
        if STORE {
            self.f_pair[q] = f;
        }
        if BLOCKED {
            // j > i >= base. A direct pair whose j lies past this range is
            // left to the incoming pass of j's range ([`incoming_pairs`]).
            if j < self.direct_end {
                if let Some(o) = force.get_mut(j - self.base) {
                    o[0] -= f[0];
                    o[1] -= f[1];
                    o[2] -= f[2];
                }
            } else {
                self.halo[j / self.block].push(Halo { k: j as u32, f });
            }
            let o = &mut force[i - self.base];
            o[0] += f[0];
            o[1] += f[1];
            o[2] += f[2];
        } else {
            let o = &mut force[j];
            o[0] -= f[0];
            o[1] -= f[1];
            o[2] -= f[2];
            let o = &mut force[i];
            o[0] += f[0];
            o[1] += f[1];
            o[2] += f[2];
        }
        // (Without clamping every pair within reach touches, and
        // [`contact_births`] has set its birth already.)
        if TRACK && CLAMP {
            let touching = raw > 0.0;
            let b = &mut self.births.step[q];
            if touching {
                if *b == NO_CONTACT {
                    *b = self.step;
                }
            } else if *b != NO_CONTACT {
                self.ended += 1;
                self.ended_steps += self.step - *b;
                *b = NO_CONTACT;
            }
            self.births.touch[q] = touching as u8;
        }
    }
}

/// Pair forces of the rows `rows` (one chunk, inside a range from `base`)
/// of the half list, scattered as they are computed (module docs,
/// "Parallel determinism"): `+F` to i and, for a direct pair (`j <
/// direct_end`), `-F` to j in `force`, which holds the range's particles
/// from `base` (a j past the range is left to the incoming pass of its
/// range); a halo pair gets the entry `(j, F)` in `halo[j / block]` (the
/// buckets of this range). Without `BLOCKED` (one block and one range)
/// j is always in `force`. Pairs are visited in pair order.
/// `births` and `f_pair` are the slices of these rows' pairs; with
/// `ctx.store` every pair force is also stored in `f_pair` (zero out of
/// reach).
///
/// Two passes per block of [`PAIR_BLOCK`] pairs: (1) the within-reach test
/// `|r_ij| < R_i + R_j`, compacting the indices of the pairs that pass
/// (branch-free, [`simd::reach_hits`]); (2) the forces of those pairs
/// ([`simd::pair_forces`], four at a time with AVX2), scattered in pair
/// order by [`Scatter`].
#[allow(clippy::too_many_arguments)]
fn pair_rows<L: NormalLaw, const TRACK: bool, const CLAMP: bool, const BLOCKED: bool>(
    ctx: &PairCtx<'_, L>,
    rows: std::ops::Range<usize>,
    base: usize,
    direct_end: usize,
    force: &mut [[f64; 3]],
    halo: &mut [Vec<Halo>],
    f_pair: &mut [[f64; 3]],
    births: Births<'_>,
) -> PairStats {
    if ctx.store {
        pair_rows_with::<L, TRACK, CLAMP, BLOCKED, true>(
            ctx, rows, base, direct_end, force, halo, f_pair, births,
        )
    } else {
        pair_rows_with::<L, TRACK, CLAMP, BLOCKED, false>(
            ctx, rows, base, direct_end, force, halo, f_pair, births,
        )
    }
}

/// [`pair_rows`] with `STORE == ctx.store`.
#[allow(clippy::too_many_arguments)]
fn pair_rows_with<
    L: NormalLaw,
    const TRACK: bool,
    const CLAMP: bool,
    const BLOCKED: bool,
    const STORE: bool,
>(
    ctx: &PairCtx<'_, L>,
    rows: std::ops::Range<usize>,
    base: usize,
    direct_end: usize,
    force: &mut [[f64; 3]],
    halo: &mut [Vec<Halo>],
    f_pair: &mut [[f64; 3]],
    births: Births<'_>,
) -> PairStats {
    let p0 = ctx.row_start[rows.start] as usize;
    let p_end = ctx.row_start[rows.end] as usize;
    if STORE {
        f_pair[..p_end - p0].fill([0.0; 3]);
    }
    let input = ctx.input.part(p0..p_end);
    let n_pairs = p_end - p0;
    let mut sink = Scatter::<TRACK, CLAMP, BLOCKED, STORE> {
        base,
        block: ctx.block,
        direct_end,
        step: ctx.step,
        force,
        halo,
        f_pair,
        births,
        ended: 0,
        ended_steps: 0,
    };
    let mut sums = simd::PairSums::default();
    // The hits of a block after the (at most 3) `carry` hits of the blocks
    // before that pass 2 has not taken yet: pass 2 takes whole quads until
    // the last block, so the k-th pair within reach of the chunk goes to
    // lane k % 4 of the sums however the pairs are cut into blocks (the
    // same statistics with or without the inner list).
    let mut buf = [0u32; PAIR_BLOCK + 4];
    let mut carry = 0;
    let mut start = 0;
    while start < n_pairs {
        let end = (start + PAIR_BLOCK).min(n_pairs);
        // Pass 1: which pairs are within reach.
        let free: &mut [u32; PAIR_BLOCK] = (&mut buf[carry..carry + PAIR_BLOCK])
            .try_into()
            .expect("PAIR_BLOCK entries");
        let n_new = simd::reach_hits(ctx.simd, &input, start..end, free);
        if TRACK {
            let hits = &buf[carry..carry + n_new];
            let b = sink.births.part(start..end);
            let (e, s) = contact_births::<CLAMP>(b, start, hits, ctx.step);
            sink.ended += e;
            sink.ended_steps += s;
        }
        // Pass 2: the forces of the pairs within reach, scattered in pair
        // order (whole quads, and the rest at the last block).
        let n_hits = carry + n_new;
        let take = if end == n_pairs {
            n_hits
        } else {
            n_hits - n_hits % 4
        };
        sink = simd::pair_forces::<L, _, CLAMP>(ctx.simd, &input, &buf[..take], &mut sums, sink);
        buf.copy_within(take..n_hits, 0);
        carry = n_hits - take;
        start = end;
    }
    let mut st = PairStats {
        ended: sink.ended,
        ended_steps: sink.ended_steps,
        contacts: sums.contacts,
        overlap_sum: sums.overlap_sum(),
        overlap_max: sums.overlap_max,
        virial: sums.virial(),
        ..PairStats::default()
    };
    // Without clamping every pair within reach is touching.
    let xmax = if CLAMP {
        sums.reach_max
    } else {
        sums.overlap_max
    };
    if xmax > ctx.max_overlap * ctx.r_min {
        (st.worst, st.worst_pair) = worst_overlap(ctx, rows);
    }
    st
}

/// The contact births of a run of listed pairs: the step at which each
/// pair's contact began ([`NO_CONTACT`] if it has none), and one flag per
/// pair, 1 when it has one. The flags hold what the steps say in a byte
/// instead of eight, so that a block of pairs finds what changed without
/// reading the steps (a contact lasts tens of steps).
#[derive(Default)]
struct Births<'a> {
    step: &'a mut [u64],
    touch: &'a mut [u8],
}

impl<'a> Births<'a> {
    fn len(&self) -> usize {
        self.step.len()
    }

    /// The first `k` pairs, and the rest.
    fn split_at(self, k: usize) -> (Births<'a>, Births<'a>) {
        let (s0, s1) = self.step.split_at_mut(k);
        let (t0, t1) = self.touch.split_at_mut(k);
        (
            Births {
                step: s0,
                touch: t0,
            },
            Births {
                step: s1,
                touch: t1,
            },
        )
    }

    /// The pairs `range`.
    fn part(&mut self, range: std::ops::Range<usize>) -> Births<'_> {
        Births {
            step: &mut self.step[range.clone()],
            touch: &mut self.touch[range],
        }
    }
}

/// Contact births of one block of pairs (`births`, the pairs from `start`
/// of the chunk; `hits`, ascending, the chunk indices of those within
/// reach): a pair out of reach ends its contact, if any; without `CLAMP`
/// a pair within reach touches, and a new contact is born at `step`. With
/// `CLAMP` the pairs within reach are left to the force pass (touching only
/// with a positive raw force). Returns the contacts ended and their summed
/// durations in steps (integers, so their order does not matter). The
/// block marks its hits, compares the marks with the flags eight pairs at
/// a time, and visits only the pairs whose state changed.
fn contact_births<const CLAMP: bool>(
    b: Births<'_>,
    start: usize,
    hits: &[u32],
    step: u64,
) -> (u64, u64) {
    let n = b.len();
    let mut within = [0u8; PAIR_BLOCK];
    let within = &mut within[..n];
    for &q in hits {
        within[q as usize - start] = 1;
    }
    let (mut ended, mut steps) = (0u64, 0u64);
    let mut k = 0;
    while k < n {
        let e = (k + 8).min(n);
        let same = match (within[k..e].try_into(), (&b.touch[k..e]).try_into()) {
            (Ok(w), Ok(t)) => u64::from_ne_bytes(w) == u64::from_ne_bytes(t),
            _ => within[k..e] == b.touch[k..e],
        };
        if !same {
            let pairs = within[k..e].iter().zip(&mut b.touch[k..e]);
            for ((&hit, flag), born) in pairs.zip(&mut b.step[k..e]) {
                let (hit, had) = (hit != 0, *flag != 0);
                if had && !hit {
                    ended += 1;
                    steps += step - *born;
                    *born = NO_CONTACT;
                    *flag = 0;
                } else if hit && !had && !CLAMP {
                    *born = step;
                    *flag = 1;
                }
            }
        }
        k = e;
    }
    (ended, steps)
}

/// The largest overlap over the smaller radius among the pairs of `rows`
/// and its pair index, if above the overlap limit (else 0): the
/// slow path of the safety check, taken only when a chunk's largest overlap
/// exceeds the limit for the smallest radius.
fn worst_overlap<L>(ctx: &PairCtx<'_, L>, rows: std::ops::Range<usize>) -> (f64, usize) {
    let (mut worst, mut at) = (0.0f64, 0usize);
    let (xr, shift, (pair, code)) = (ctx.input.xr(), ctx.input.shift(), ctx.input.pairs());
    for i in rows {
        let a = xr[i];
        for p in ctx.row_start[i] as usize..ctx.row_start[i + 1] as usize {
            let j = pair[p][1] as usize;
            let s = &shift[code[p] as usize & (IMAGE_TABLE - 1)];
            let b = &xr[j];
            let d = [a[0] - b[0] - s[0], a[1] - b[1] - s[1], a[2] - b[2] - s[2]];
            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let reach = a[3] + b[3];
            if r2 < reach * reach {
                let ratio = (reach - r2.sqrt()) / a[3].min(b[3]);
                if ratio > ctx.max_overlap && ratio > worst {
                    (worst, at) = (ratio, p);
                }
            }
        }
    }
    (worst, at)
}

// What one particle pass does after the pair forces:
/// gather the forces into accelerations, no kick (initial forces);
const GATHER: u8 = 0;
/// gather and the closing half kick of the step;
const GATHER_KICK: u8 = 1;
/// gather, closing half kick, then the opening half kick and drift of the
/// next step (the same operations in the same order as two passes), the
/// accelerations used and not stored (the step's last pass and a sampling
/// step's store them: the next pass that reads them is a [`KICK_DRIFT`]
/// after those; 24 B per grain less written each step);
const GATHER_KICK_DRIFT: u8 = 2;
/// opening half kick and drift with the stored accelerations.
const KICK_DRIFT: u8 = 3;

/// The particle-pass arrays of consecutive particles from `first` (a chunk
/// for [`particle_pass`], or a range).
struct GrainRun<'a> {
    first: usize,
    /// The summed forces (read by the gathering passes, after the halo
    /// entries); the fused pass ([`GATHER_KICK_DRIFT`]) sets them to +0.0
    /// as it reads them.
    force: &'a mut [[f64; 3]],
    inv_mass: &'a [f64],
    vel: &'a mut [[f64; 3]],
    acc: &'a mut [[f64; 3]],
    xr: &'a mut [[f64; 4]],
    disp: &'a mut [[f64; 3]],
}

impl<'a> GrainRun<'a> {
    /// The first `k` particles, and the rest.
    fn split(self, k: usize) -> (GrainRun<'a>, GrainRun<'a>) {
        let (f0, f1) = self.force.split_at_mut(k);
        let (m0, m1) = self.inv_mass.split_at(k);
        let (v0, v1) = self.vel.split_at_mut(k);
        let (a0, a1) = self.acc.split_at_mut(k);
        let (x0, x1) = self.xr.split_at_mut(k);
        let (d0, d1) = self.disp.split_at_mut(k);
        (
            GrainRun {
                first: self.first,
                force: f0,
                inv_mass: m0,
                vel: v0,
                acc: a0,
                xr: x0,
                disp: d0,
            },
            GrainRun {
                first: self.first + k,
                force: f1,
                inv_mass: m1,
                vel: v1,
                acc: a1,
                xr: x1,
                disp: d1,
            },
        )
    }
}

/// Turn the summed forces of a chunk of particles into accelerations, kick,
/// and drift the unwrapped positions, accumulating the non-affine
/// displacements (module docs of [`crate::neighbor`]), as `PASS` says;
/// returns the chunk's largest displacement and its first non-finite
/// particle.
fn particle_pass<const PASS: u8>(
    simd: bool,
    gdot: f64,
    half_ly: f64,
    half_dt: f64,
    dt: f64,
    c: GrainRun<'_>,
) -> DriftStats {
    use crate::integrate::{drift, kick};
    let mut st = DriftStats::default();
    let mut max2 = 0.0f64;
    // The largest square of each peculiar velocity component.
    let mut speed2 = [0.0f64; 3];
    // Sum of every drifted coordinate and velocity: a NaN or infinity
    // anywhere makes it non-finite (then the chunk is searched again).
    let mut check = 0.0f64;
    let gather = PASS != KICK_DRIFT;
    let first_kick = PASS == GATHER_KICK || PASS == GATHER_KICK_DRIFT;
    let drifts = PASS == GATHER_KICK_DRIFT || PASS == KICK_DRIFT;
    // Equal-length slices and an index loop: no bounds checks inside.
    let len = c.vel.len();
    let (vel, accel, xr, disp) = (
        &mut c.vel[..len],
        &mut c.acc[..len],
        &mut c.xr[..len],
        &mut c.disp[..len],
    );
    let (force, inv_mass) = (&mut c.force[..len], &c.inv_mass[..len]);
    // The fused pass clears the forces it has read (for the next pair pass).
    let clear = PASS == GATHER_KICK_DRIFT;
    // The common pass of a step, four-wide (same bits).
    let fast = if PASS == GATHER_KICK_DRIFT {
        let k = simd::KickDrift {
            gdot,
            half_ly,
            half_dt,
            dt,
        };
        simd::gather_kick_drift(simd, k, force, inv_mass, vel, xr, disp)
    } else {
        None
    };
    // The stored accelerations, or (fused pass) a scratch one.
    let store = PASS != GATHER_KICK_DRIFT;
    let mut scratch = [0.0; 3];
    let scalar_len = match fast {
        Some((m, c, v)) => {
            (max2, check, speed2) = (m, c, [v, 0.0, 0.0]);
            0
        }
        None => len,
    };
    // Last particle first (module docs, "Sweep directions").
    for k in (0..scalar_len).rev() {
        let a = if store { &mut accel[k] } else { &mut scratch };
        let (v, r, d, im) = (&mut vel[k], &mut xr[k], &mut disp[k], inv_mass[k]);
        if gather {
            let f = force[k];
            if clear {
                force[k] = [0.0; 3];
            }
            a[0] = f[0] * im;
            a[1] = f[1] * im;
            a[2] = f[2] * im;
        }
        if first_kick {
            v[0] = kick(v[0], a[0], half_dt);
            v[1] = kick(v[1], a[1], half_dt);
            v[2] = kick(v[2], a[2], half_dt);
        }
        if drifts {
            let u = gdot * (r[1] - half_ly);
            v[0] = kick(v[0], a[0], half_dt);
            v[1] = kick(v[1], a[1], half_dt);
            v[2] = kick(v[2], a[2], half_dt);
            let pec = [v[0] - u, v[1], v[2]];
            d[0] += pec[0] * dt;
            d[1] += pec[1] * dt;
            d[2] += pec[2] * dt;
            for (m, p) in speed2.iter_mut().zip(pec) {
                // (max_pd's operand order: NaN keeps the old maximum.)
                if p * p > *m {
                    *m = p * p;
                }
            }
            r[0] = drift(r[0], v[0], dt);
            r[1] = drift(r[1], v[1], dt);
            r[2] = drift(r[2], v[2], dt);
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if d2 > max2 {
                max2 = d2;
            }
            check += (r[0] + r[1] + r[2]) + (v[0] + v[1] + v[2]);
        }
    }
    if drifts && !check.is_finite() {
        st.bad = xr
            .iter()
            .zip(vel.iter())
            .position(|(r, v)| !(r[0] + r[1] + r[2] + v[0] + v[1] + v[2]).is_finite());
        st.bad = st.bad.map(|k| c.first + k);
    }
    st.max_disp = max2.sqrt();
    st.max_speed = ((speed2[0] + speed2[1]) + speed2[2]).sqrt();
    st
}

/// The particle-pass arrays of a run of ranges (module docs, "Parallel
/// determinism") and their statistics, one per chunk.
struct RangeRun<'a> {
    grains: GrainRun<'a>,
    stats: &'a mut [DriftStats],
}

impl<'a> RangeRun<'a> {
    /// The first `k` particles (a multiple of [`PARTICLE_CHUNK`]), and the rest.
    fn split(self, k: usize) -> (RangeRun<'a>, RangeRun<'a>) {
        let (g0, g1) = self.grains.split(k);
        let (s0, s1) = self.stats.split_at_mut(k / PARTICLE_CHUNK);
        (
            RangeRun {
                grains: g0,
                stats: s0,
            },
            RangeRun {
                grains: g1,
                stats: s1,
            },
        )
    }
}

/// `f(arrays of the range)` for each range `bounds[r]..bounds[r + 1]`,
/// last range first (module docs, "Sweep directions"); with `parallel` on
/// the rayon pool, split as [`pair_ranges`] splits: at the top the
/// lower half goes to the calling thread, as in the pair loop (so with two
/// threads each thread sweeps back over about the range its pair loop just
/// swept), below that the upper half (each thread's ranges last first).
fn sweep_back<F: Fn(RangeRun<'_>) + Sync>(
    run: RangeRun<'_>,
    bounds: &[usize],
    parallel: bool,
    top: bool,
    f: &F,
) {
    if bounds.len() <= 2 {
        f(run);
        return;
    }
    let m = bounds.len() / 2;
    let (a, b) = run.split(bounds[m] - bounds[0]);
    let low = move || sweep_back(a, &bounds[..=m], parallel, false, f);
    let high = move || sweep_back(b, &bounds[m..], parallel, false, f);
    if !parallel {
        high();
        low();
    } else if top {
        rayon::join(low, high);
    } else {
        rayon::join(high, low);
    }
}

/// End of the direct pairs of row `i` (module docs, "Parallel
/// determinism"): a pair `(i, j)` is direct when j lies in i's force block
/// of `block` particles or the next one, `j < direct_end(i)`.
fn direct_end(i: usize, block: usize, n: usize) -> usize {
    ((i / block + 2) * block).min(n)
}

/// Cut the rows `0..n` into `parts` ranges of whole chunks of
/// [`PARTICLE_CHUNK`] with about as much work each (`row_start` as in the
/// list): the listed pairs of a range's rows plus, after the first range,
/// `extra` more (its incoming pass, [`collect_incoming`]: about 1.2 % of
/// the pairs at 1e5 grains). `bounds` gets the boundaries, first 0, last n
/// (fewer ranges when chunks run out). Only the work moves with the cut,
/// never a bit of any result (module docs, "Parallel determinism").
fn row_ranges(row_start: &[u32], n: usize, parts: usize, extra: u64, bounds: &mut Vec<usize>) {
    bounds.clear();
    bounds.push(0);
    let (parts, chunks) = (parts.max(1) as u64, n.div_ceil(PARTICLE_CHUNK));
    let total = row_start[n] as u64;
    let extra = extra.min(total / parts);
    // With W the work of each range, range 0 has W pairs and the others
    // W - extra, so boundary t lies at t W - (t - 1) extra.
    let w = (total + (parts - 1) * extra) / parts;
    for t in 1..parts {
        let want = t * w - (t - 1) * extra;
        // The first chunk start with at least `want` pairs before it.
        let (mut a, mut b) = (0, chunks);
        while a < b {
            let c = (a + b) / 2;
            if (row_start[c * PARTICLE_CHUNK] as u64) < want {
                a = c + 1;
            } else {
                b = c;
            }
        }
        let at = a * PARTICLE_CHUNK;
        if at > bounds[bounds.len() - 1] && at < n {
            bounds.push(at);
        }
    }
    bounds.push(n);
}

/// Cut the grains `0..n` into `parts` ranges of as many whole chunks of
/// [`PARTICLE_CHUNK`] (the work of a particle pass is per grain; the pair
/// loop's ranges, [`row_ranges`], hold as many pairs, and the rows of the
/// first grains, which list the pairs across the periodic image of the
/// slowest index, hold more pairs each). `bounds` gets the boundaries,
/// first 0, last n.
fn grain_ranges(n: usize, parts: usize, bounds: &mut Vec<usize>) {
    let chunks = n.div_ceil(PARTICLE_CHUNK);
    let parts = parts.clamp(1, chunks.max(1));
    bounds.clear();
    bounds.extend((0..parts).map(|t| t * chunks / parts * PARTICLE_CHUNK));
    bounds.push(n);
}

/// How the rows are shared among threads (module docs, "Balance"): the
/// ranges of the pair loop and each range's incoming pairs, and the ranges
/// of the particle passes. Only the work moves with it, never a bit of any
/// result.
#[derive(Debug, Clone)]
struct Balance {
    /// The ranges `ranges[r]..ranges[r + 1]` of the pair loop.
    ranges: Vec<usize>,
    /// The ranges of the particle passes, as many for as many threads
    /// ([`grain_ranges`]).
    grains: Vec<usize>,
    /// The list (builds, inner filters) and the number of ranges asked for
    /// that `ranges` was cut for.
    list: Option<(u64, u64, usize)>,
    /// Each range's incoming pairs ([`collect_incoming`]; none for range 0),
    /// collected by the range itself, in its pair loop, after a cut.
    incoming: Vec<simd::PairList>,
}

impl Balance {
    /// One range of `n` rows, until the first pair loop cuts them.
    fn new(n: usize) -> Self {
        Balance {
            ranges: vec![0, n],
            grains: vec![0, n],
            list: None,
            incoming: Vec::new(),
        }
    }

    /// Cut the rows `0..n` again, into `parts` ranges of as many listed
    /// pairs, for the list `key` (`row_start` as in the list), unless
    /// `ranges` was cut for it; true when it cuts (each range then collects
    /// its incoming pairs). The incoming work of a range is taken as the
    /// mean of the last cut's. The particle passes get `parts` ranges of
    /// as many grains.
    fn recut(&mut self, key: (u64, u64, usize), row_start: &[u32], n: usize, parts: usize) -> bool {
        if self.list == Some(key) {
            return false;
        }
        let nr = self.ranges.len() - 1;
        // (`incoming` has one list per range after every cut.)
        let extra = if nr > 1 {
            let k: usize = self.incoming[1..].iter().map(|l| l.pairs().len()).sum();
            (k / (nr - 1)) as u64
        } else {
            0
        };
        row_ranges(row_start, n, parts, extra, &mut self.ranges);
        grain_ranges(n, parts, &mut self.grains);
        self.incoming
            .resize_with(self.ranges.len() - 1, simd::PairList::default);
        self.list = Some(key);
        true
    }
}

/// The pairs of the incoming pass of the range `lo..hi` (module docs,
/// "Parallel determinism"; [`incoming_pairs`]): the direct pairs of rows
/// before `lo` whose j lies in the range (`pair`, `code` and `row_start`
/// of the list; `n` particles in blocks of `block`). They can only come
/// from rows of the force block before `lo`'s (direct pairs reach one
/// block ahead), and each row's j ascend, so each row gives one run;
/// copied in pair order into `out`.
fn collect_incoming(
    row_start: &[u32],
    (pair, code): (&[[u32; 2]], &[u8]),
    (lo, hi): (usize, usize),
    (block, n): (usize, usize),
    out: &mut simd::PairList,
) {
    let e = out.edit();
    e.pair.clear();
    e.code.clear();
    for i in (lo / block).saturating_sub(1) * block..lo {
        let (p0, p1) = (row_start[i] as usize, row_start[i + 1] as usize);
        let row = &pair[p0..p1];
        if row.last().is_none_or(|p| (p[1] as usize) < lo) {
            continue;
        }
        let end = direct_end(i, block, n).min(hi);
        let a = p0 + row.partition_point(|p| (p[1] as usize) < lo);
        let b = p0 + row.partition_point(|p| (p[1] as usize) < end);
        e.pair.extend_from_slice(&pair[a..b]);
        e.code.extend_from_slice(&code[a..b]);
    }
}

/// Subtract from `force` (the particles `lo..hi`) the halo entries aimed
/// at them (module docs, "Parallel determinism"): the buckets of every
/// range in order (`halo` holds `nb` per range, `ranges` of them), each in
/// pair order, so every particle gets its halo terms in pair order.
fn apply_halo(
    halo: &[Vec<Halo>],
    nb: usize,
    ranges: usize,
    block: usize,
    lo: usize,
    hi: usize,
    force: &mut [[f64; 3]],
) {
    for t in lo / block..hi.div_ceil(block) {
        for r in 0..ranges {
            for e in &halo[r * nb + t] {
                let k = e.k as usize;
                if (lo..hi).contains(&k) {
                    let o = &mut force[k - lo];
                    o[0] -= e.f[0];
                    o[1] -= e.f[1];
                    o[2] -= e.f[2];
                }
            }
        }
    }
}

/// The incoming pass of the range from `lo` (module docs, "Parallel
/// determinism"): the direct pairs of earlier rows whose j lies in the
/// range, which the ranges of those rows skipped (`input`, from
/// [`collect_incoming`]), their forces computed again (the same bits:
/// the same two passes on the same inputs) and `-F` into `force` (from
/// `lo`), in pair order, before the range's own rows.
fn incoming_pairs<L: NormalLaw, const CLAMP: bool>(
    simd: bool,
    input: &simd::PairInput<'_, L>,
    lo: usize,
    force: &mut [[f64; 3]],
) {
    let mut sink = Incoming { lo, force };
    let mut sums = simd::PairSums::default();
    let mut hits = [0u32; PAIR_BLOCK];
    let n = input.pairs().0.len();
    let mut start = 0;
    while start < n {
        let end = (start + PAIR_BLOCK).min(n);
        let k = simd::reach_hits(simd, input, start..end, &mut hits);
        sink = simd::pair_forces::<L, _, CLAMP>(simd, input, &hits[..k], &mut sums, sink);
        start = end;
    }
}

/// The sink of [`incoming_pairs`]: `-F` to j only (i, the statistics and
/// the contact births belong to the range of the row).
struct Incoming<'a> {
    lo: usize,
    force: &'a mut [[f64; 3]],
}

impl simd::PairSink for Incoming<'_> {
    #[inline(always)]
    fn apply(&mut self, _q: usize, [_, j]: [u32; 2], frc: [f64; 4]) {
        let o = &mut self.force[j as usize - self.lo];
        o[0] -= frc[0];
        o[1] -= frc[1];
        o[2] -= frc[2];
    }
}

/// The arrays of one or more consecutive ranges of the pair loop, each
/// starting at the first range's start: `force` (from its first row),
/// `f_pair` and `births` (from its first pair; `births` empty without
/// contact tracking), `stats` (one per chunk), `halo` (`nb` buckets per
/// range), and per range its incoming pairs ([`Balance`]).
struct PairRun<'a> {
    force: &'a mut [[f64; 3]],
    f_pair: &'a mut [[f64; 3]],
    births: Births<'a>,
    stats: &'a mut [PairStats],
    halo: &'a mut [Vec<Halo>],
    incoming: &'a mut [simd::PairList],
}

impl<'a> PairRun<'a> {
    /// The first `ranges` ranges (`rows` rows, `pairs` pairs, `nb` halo
    /// buckets each), and the rest.
    fn split(self, ranges: usize, rows: usize, pairs: usize, nb: usize) -> (Self, Self) {
        let (f0, f1) = self.force.split_at_mut(rows);
        let (p0, p1) = self.f_pair.split_at_mut(pairs);
        let nbirths = pairs.min(self.births.len());
        let (b0, b1) = self.births.split_at(nbirths);
        let (s0, s1) = self.stats.split_at_mut(rows / PARTICLE_CHUNK);
        let (h0, h1) = self.halo.split_at_mut(ranges * nb);
        let (i0, i1) = self.incoming.split_at_mut(ranges);
        (
            PairRun {
                force: f0,
                f_pair: p0,
                births: b0,
                stats: s0,
                halo: h0,
                incoming: i0,
            },
            PairRun {
                force: f1,
                f_pair: p1,
                births: b1,
                stats: s1,
                halo: h1,
                incoming: i1,
            },
        )
    }
}

/// Pair forces of the rows `lo..hi`, one range (module docs, "Parallel
/// determinism"): clear what needs it, the incoming pass (`r > 0`; its
/// pairs collected first after a cut), then the range's rows chunk by
/// chunk. `run` holds range `r`'s arrays.
fn pair_range<L: NormalLaw, const TRACK: bool, const CLAMP: bool>(
    ctx: &PairCtx<'_, L>,
    r: usize,
    lo: usize,
    hi: usize,
    run: PairRun<'_>,
) {
    let PairRun {
        force,
        f_pair,
        births,
        stats,
        halo,
        incoming,
    } = run;
    let (n, block, rs) = (ctx.input.xr().len(), ctx.block, ctx.row_start);
    if ctx.clear {
        force.as_flattened_mut().fill(0.0);
    }
    halo.iter_mut().for_each(Vec::clear);
    if r > 0 {
        if ctx.collect {
            let list = ctx.input.pairs();
            collect_incoming(rs, list, (lo, hi), (block, n), &mut incoming[0]);
        }
        let mine = ctx.input.with_pairs(&incoming[0]);
        incoming_pairs::<L, CLAMP>(ctx.simd, &mine, lo, force);
    }
    // One block and one range: every j is direct and in `force`.
    let blocked = n > block || hi - lo < n;
    let (mut f_rest, mut b_rest) = (f_pair, births);
    for (k, st) in stats.iter_mut().enumerate() {
        let first = lo + k * PARTICLE_CHUNK;
        let rows = first..(first + PARTICLE_CHUNK).min(hi);
        let len = (rs[rows.end] - rs[rows.start]) as usize;
        let (fp, f_tail) = std::mem::take(&mut f_rest).split_at_mut(len);
        f_rest = f_tail;
        let (b, b_tail) = std::mem::take(&mut b_rest).split_at(if TRACK { len } else { 0 });
        b_rest = b_tail;
        let end = direct_end(first, block, n);
        *st = if blocked {
            pair_rows::<L, TRACK, CLAMP, true>(ctx, rows, lo, end, force, halo, fp, b)
        } else {
            pair_rows::<L, TRACK, CLAMP, false>(ctx, rows, lo, end, force, halo, fp, b)
        };
    }
}

/// Pair forces of the ranges `bounds[r]..bounds[r + 1]` (module docs,
/// "Parallel determinism"), on the rayon pool with `parallel` (recursive
/// halving at range boundaries; nothing is allocated), else in order: the
/// same operations either way. `run` starts at the first range, range `r0`
/// of the step.
fn pair_ranges<L: NormalLaw, const TRACK: bool, const CLAMP: bool>(
    ctx: &PairCtx<'_, L>,
    parallel: bool,
    r0: usize,
    bounds: &[usize],
    run: PairRun<'_>,
) {
    let (lo, hi) = (bounds[0], bounds[bounds.len() - 1]);
    if bounds.len() <= 2 {
        pair_range::<L, TRACK, CLAMP>(ctx, r0, lo, hi, run);
        return;
    }
    let (rs, nb) = (ctx.row_start, ctx.input.xr().len().div_ceil(ctx.block));
    let m = bounds.len() / 2;
    let mid = bounds[m];
    let (a, b) = run.split(m, mid - lo, (rs[mid] - rs[lo]) as usize, nb);
    let (l, r) = (&bounds[..=m], &bounds[m..]);
    let left = || pair_ranges::<L, TRACK, CLAMP>(ctx, parallel, r0, l, a);
    let right = || pair_ranges::<L, TRACK, CLAMP>(ctx, parallel, r0 + m, r, b);
    if parallel {
        rayon::join(left, right);
    } else {
        left();
        right();
    }
}

/// Call `$body` with `$l` bound to the concrete law inside `$law` (one match per call).
macro_rules! with_law {
    ($law:expr, $l:ident => $body:expr) => {
        match $law {
            Law::Linear($l) => $body,
            Law::Hertz($l) => $body,
            Law::Power($l) => $body,
        }
    };
}

/// Smallest and largest of the radii (m).
fn radius_range(radius: &[f64]) -> (f64, f64) {
    radius.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &r| {
        (lo.min(r), hi.max(r))
    })
}

/// A running sheared-box simulation.
#[derive(Debug, Clone)]
pub struct Simulation {
    spec: SimulationSpec,
    run: RunParameters,
    /// Public state: positions inside the box, laboratory velocities
    /// (updated by [`Simulation::publish`] whenever a call returns).
    particles: Particles,
    domain: LeesEdwards,
    nl: NeighborList,
    /// Working positions (unwrapped since the last build) and radii.
    xr: Vec<[f64; 4]>,
    /// Working velocities (no Lees–Edwards jump since the last build).
    vel: Vec<[f64; 3]>,
    /// Working accelerations (as of the last pass that stores them: the
    /// closing pass of each call and of a sampling step, or a force
    /// refresh; see [`GATHER_KICK_DRIFT`]), masses and inverse masses.
    acc: Vec<[f64; 3]>,
    mass: Vec<f64>,
    inv_mass: Vec<f64>,
    /// Spatial sorting: the working arrays (and the neighbour list) hold
    /// the particles in cell order from the last build; `perm[k]` is the
    /// public (original) id of working particle `k`.
    perm: Vec<u32>,
    /// Smallest radius (m).
    r_min: f64,
    /// The pair forces, stored on the last evaluation of a call.
    f_pair: Vec<[f64; 3]>,
    /// Summed pair forces per particle (module docs, "Parallel determinism").
    force: Vec<[f64; 3]>,
    /// Every entry of `force` is +0.0: the fused pass
    /// ([`GATHER_KICK_DRIFT`]) clears what it reads, so the next pair pass
    /// need not clear the array itself.
    force_zero: bool,
    /// With contact tracking, one flag per listed pair: 1 when its birth
    /// (`NeighborList` births) is set ([`Births`]); made from the births
    /// again whenever the list changes (`touch_list`).
    touch: Vec<u8>,
    /// The list (builds, inner filters) that `touch` was made for.
    touch_list: Option<(u64, u64)>,
    /// Halo buckets, `[range][target block]` flattened.
    halo: Vec<Vec<Halo>>,
    /// The ranges of the pair loop and the particle passes (module docs,
    /// "Balance").
    balance: Balance,
    shift: [[f64; 4]; IMAGE_TABLE],
    build_step: u64,
    skin_tuner: SkinTuner,
    drift_stats: Vec<DriftStats>,
    pair_stats: Vec<PairStats>,
    contact_sums: ContactAccumulator,
    step: u64,
    samples: Vec<Sample>,
    ended: Ended,
    packing: PackingReport,
    wall_seconds: f64,
    threads: usize,
}

impl Simulation {
    /// Validate `spec`, generate the packing and the initial shear velocities,
    /// build the neighbour list and evaluate the initial forces.
    pub fn new(spec: SimulationSpec) -> Result<Simulation> {
        let run = spec.validate()?;
        let mut rng = Rng::new(spec.seed);
        let d = run.mean_diameter;
        let mut diam = spec.diameter.sample(run.n_particles, &mut rng);
        let solid: f64 = diam
            .iter()
            .map(|x| std::f64::consts::PI / 6.0 * x * x * x)
            .sum();
        let scale = (spec.solid_fraction * run.volume / solid).cbrt();
        diam.iter_mut().for_each(|x| *x *= scale);
        let (pos, mut packing) =
            scene::random_packing(run.box_length, &diam, d, spec.packing, &mut rng)?;
        packing.diameter_scale = scale;
        let radius: Vec<f64> = diam.iter().map(|x| 0.5 * x).collect();
        let (r_min, r_max) = radius_range(&radius);
        let mut particles = Particles::new(pos, radius, spec.density);
        let domain = LeesEdwards::new(run.box_length, run.shear_rate_per_s)?;
        particles.velocity = scene::shear_velocities(
            &domain,
            &particles.position,
            &particles.mass,
            d,
            spec.fluctuation,
            &mut rng,
        );
        let mut nl = NeighborList::new(
            run.n_particles,
            r_max,
            spec.skin * d,
            &domain,
            spec.track_contact_durations,
        )?;
        nl.set_inner_skin(spec.inner_skin.map(|s| s * d));
        let mass = particles.mass.clone();
        let inv_mass = particles.inv_mass.clone();
        let mut sim = Simulation {
            spec,
            run,
            particles,
            domain,
            nl,
            xr: Vec::new(),
            vel: Vec::new(),
            acc: vec![[0.0; 3]; run.n_particles],
            mass: Vec::new(),
            inv_mass: Vec::new(),
            perm: (0..run.n_particles as u32).collect(),
            r_min: 0.0,
            f_pair: Vec::new(),
            force: Vec::new(),
            force_zero: false,
            touch: Vec::new(),
            touch_list: None,
            halo: Vec::new(),
            balance: Balance::new(run.n_particles),
            shift: [[0.0; 4]; IMAGE_TABLE],
            build_step: 0,
            skin_tuner: SkinTuner::new(),
            drift_stats: Vec::new(),
            pair_stats: Vec::new(),
            contact_sums: ContactAccumulator::default(),
            step: 0,
            samples: Vec::new(),
            ended: Ended::default(),
            packing,
            wall_seconds: 0.0,
            threads: 1,
        };
        sim.mass = mass;
        sim.inv_mass = inv_mass;
        sim.r_min = r_min;
        sim.refresh_forces()?;
        Ok(sim)
    }

    /// Reload the working state from the public one, rebuild the list and
    /// recompute forces and accelerations (after an external change of state).
    fn refresh_forces(&mut self) -> Result<()> {
        let n = self.particles.len();
        let p = &self.particles;
        self.xr.clear();
        self.xr.extend(self.perm.iter().map(|&o| {
            let (r, rad) = (p.position[o as usize], p.radius[o as usize]);
            [r[0], r[1], r[2], rad]
        }));
        self.vel.clear();
        self.vel
            .extend(self.perm.iter().map(|&o| p.velocity[o as usize]));
        self.drift_stats
            .resize(n.div_ceil(PARTICLE_CHUNK), DriftStats::default());
        let parallel = self.parallel();
        self.rebuild(parallel);
        let track = self.spec.track_contact_durations;
        let law = self.spec.law;
        with_law!(law, l => if track {
            self.pair_forces::<_, true>(l, parallel, true)
        } else {
            self.pair_forces::<_, false>(l, parallel, true)
        })?;
        self.particle_pass::<GATHER>(parallel);
        self.publish();
        Ok(())
    }

    /// Wrap the working state into the box (Lees–Edwards rules) and rebuild
    /// the neighbour list from it.
    fn rebuild(&mut self, parallel: bool) {
        let dom = self.domain;
        let wrap = |(r, v): (&mut [f64; 4], &mut [f64; 3])| {
            let mut p = [r[0], r[1], r[2]];
            dom.periodize(&mut p, v);
            r[0] = p[0];
            r[1] = p[1];
            r[2] = p[2];
        };
        if parallel {
            self.xr
                .par_iter_mut()
                .zip(self.vel.par_iter_mut())
                .for_each(wrap);
        } else {
            self.xr.iter_mut().zip(self.vel.iter_mut()).for_each(wrap);
        }
        self.sort_by_cell(parallel);
        let e = self
            .nl
            .rebuild_packed(&self.domain, &self.xr, self.step, parallel);
        self.ended.count += e.count;
        self.ended.steps += e.steps;
        self.build_step = self.step;
        self.update_shifts();
        // (The stored pair forces are stale after a build until the next
        // evaluation that stores them, with or without the inner list.)
        self.nl
            .split_inner(&self.xr, &self.vel, &self.shift, parallel);
    }

    /// Whether steps run on the rayon pool: with more than one thread and
    /// at least `parallel_min_particles` particles (the bits are the same
    /// either way).
    fn parallel(&self) -> bool {
        rayon::current_num_threads() > 1 && self.xr.len() >= self.spec.parallel_min_particles
    }

    /// Adaptive skin, before a build: count the interval that ends and, at
    /// the end of a trial, move the skin one step (module docs).
    fn tune_skin(&mut self) {
        let (d, skin) = (self.run.mean_diameter, self.nl.skin());
        let hi = (SKIN_MAX_OVER_D * d).min(self.nl.max_skin(&self.domain) * (1.0 - 1e-9));
        let lo = (SKIN_MIN_OVER_D * d).min(hi);
        let steps = self.nl.steps_since_rebuild();
        if let Some(new) =
            self.skin_tuner
                .next_skin(steps, self.nl.outer_pairs(), self.xr.len(), skin, lo, hi)
        {
            if new != skin {
                // Within max_skin: cannot fail.
                self.nl
                    .set_skin(new, &self.domain)
                    .expect("adaptive skin within the box limit");
            }
        }
    }

    /// Spatial sorting: renumber the working particles in the neighbour
    /// list's cell order (contiguous cells, so a row's neighbours are near
    /// in memory at any N), carrying the contact birth steps over to the
    /// new numbering. Deterministic (a stable counting sort; with
    /// `parallel` the cells are found on the pool).
    fn sort_by_cell(&mut self, parallel: bool) {
        let order = self.nl.cell_order(&self.xr, parallel);
        if crate::neighbor::is_identity(order, parallel) {
            self.nl.cells_follow_renumbering(parallel);
            return;
        }
        fn gather<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[u32], parallel: bool) {
            let old = std::mem::take(v);
            crate::neighbor::gather_into(v, &old, order, parallel);
        }
        let order = order.to_vec();
        gather(&mut self.xr, &order, parallel);
        gather(&mut self.vel, &order, parallel);
        gather(&mut self.acc, &order, parallel);
        gather(&mut self.mass, &order, parallel);
        gather(&mut self.inv_mass, &order, parallel);
        gather(&mut self.perm, &order, parallel);
        self.nl.cells_follow_renumbering(parallel);
        self.nl.renumber(&order);
    }

    /// The image shift table at the current step (see [`ImageCode`]): the
    /// offset advances continuously from its value at the build.
    fn update_shifts(&mut self) {
        let l = self.domain.length();
        let jump = self.domain.velocity_jump();
        let off =
            self.nl.build_offset + jump * ((self.step - self.build_step) as f64 * self.run.dt);
        for (c, s) in self.shift.iter_mut().enumerate().take(IMAGE_CODES) {
            let ic = ImageCode::unpack(c as u8);
            let (k, m, n) = (ic.k as f64, ic.m as f64, ic.n as f64);
            *s = [k * off + m * l[0], k * l[1], n * l[2], k * jump];
        }
    }

    /// Copy the working state into the public one (original particle
    /// order), in the box.
    fn publish(&mut self) {
        let dom = self.domain;
        let p = &mut self.particles;
        for (((r, v), a), &o) in self.xr.iter().zip(&self.vel).zip(&self.acc).zip(&self.perm) {
            let o = o as usize;
            let (mut pos, mut vel) = ([r[0], r[1], r[2]], *v);
            dom.periodize(&mut pos, &mut vel);
            p.position[o] = pos;
            p.velocity[o] = vel;
            p.acceleration[o] = *a;
        }
    }

    fn pair_forces<L: NormalLaw, const TRACK: bool>(
        &mut self,
        law: L,
        parallel: bool,
        store: bool,
    ) -> Result<()> {
        let np = self.nl.pairs().len();
        let n = self.xr.len();
        let n_chunks = n.div_ceil(PARTICLE_CHUNK);
        self.f_pair.resize(np, [0.0; 3]);
        self.pair_stats
            .resize(n_chunks.max(1), PairStats::default());
        let parts = if parallel {
            RANGES_PER_THREAD * rayon::current_num_threads()
        } else {
            1
        };
        // (Cut again when the list changes: a build or an inner filter.)
        let list = (self.nl.rebuilds(), self.nl.inner_filters(), parts);
        let collect = self.balance.recut(list, &self.nl.row_start, n, parts);
        let nr = self.balance.ranges.len() - 1;
        let ctx = PairCtx {
            clamped: self.spec.tension == Tension::Clamped,
            input: self.nl.list.input(law, &self.xr, &self.vel, &self.shift),
            row_start: &self.nl.row_start,
            step: self.step,
            r_min: self.r_min,
            max_overlap: self.spec.max_overlap_over_radius,
            simd: simd::avx2_available(),
            store,
            block: self.spec.force_block_particles,
            collect,
            clear: !self.force_zero,
        };
        self.force_zero = false;
        let births = if TRACK {
            let list = (self.nl.rebuilds(), self.nl.inner_filters());
            if self.touch_list != Some(list) || self.touch.len() != self.nl.birth.len() {
                self.touch.clear();
                let flags = self.nl.birth.iter().map(|&b| (b != NO_CONTACT) as u8);
                self.touch.extend(flags);
                self.touch_list = Some(list);
            }
            Births {
                step: &mut self.nl.birth,
                touch: &mut self.touch,
            }
        } else {
            Births::default()
        };
        let nb = n.div_ceil(ctx.block);
        self.halo.resize_with(nr * nb, Vec::new);
        // (A new length only with a new particle count, and then
        // `force_zero` is false: a new scene or a restored one.)
        self.force.resize(n, [0.0; 3]);
        let bal = &mut self.balance;
        let run = PairRun {
            force: &mut self.force[..],
            f_pair: &mut self.f_pair[..],
            births,
            stats: &mut self.pair_stats[..n_chunks],
            halo: &mut self.halo[..nr * nb],
            incoming: &mut bal.incoming[..],
        };
        let b = &bal.ranges;
        if ctx.clamped {
            pair_ranges::<L, TRACK, true>(&ctx, parallel, 0, b, run);
        } else {
            pair_ranges::<L, TRACK, false>(&ctx, parallel, 0, b, run);
        }
        let mut worst = PairStats::default();
        for s in &self.pair_stats[..n_chunks] {
            self.ended.count += s.ended;
            self.ended.steps += s.ended_steps;
            if s.worst > worst.worst {
                worst.worst = s.worst;
                worst.worst_pair = s.worst_pair;
            }
        }
        let limit = self.spec.max_overlap_over_radius;
        if worst.worst > limit {
            self.publish();
            let [i, j] = self.nl.pairs()[worst.worst_pair];
            let (i, j) = (
                self.perm[i as usize] as usize,
                self.perm[j as usize] as usize,
            );
            let (i, j) = (i.min(j), i.max(j));
            let (d, _) = self
                .domain
                .separation(&self.particles.position[i], &self.particles.position[j]);
            let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let x = self.particles.radius[i] + self.particles.radius[j] - dist;
            return Err(Error::NoConvergence(format!(
                "step {} (strain {:.4}): particles {i} and {j} overlap by {x:.3e} m, {:.3} of the smaller radius (limit {limit}, run.max_overlap_over_radius); the contacts are too soft for this state or dt = {:.3e} s is too large: try a smaller dt (e.g. a larger contact_time_fraction), a stiffer law, a lower shear rate, or accept larger overlaps with a higher run.max_overlap_over_radius (at most 1)",
                self.step,
                self.strain(),
                worst.worst,
                self.run.dt
            )));
        }
        Ok(())
    }

    /// One particle pass (`PASS`) over all particles, in the grain ranges
    /// of the last cut ([`Balance`]; the gathering passes first subtract
    /// the range's halo entries, [`apply_halo`]) and chunks of
    /// [`PARTICLE_CHUNK`], backward
    /// (module docs, "Sweep directions"); returns the first non-finite
    /// particle of a drift.
    fn particle_pass<const PASS: u8>(&mut self, parallel: bool) -> Option<usize> {
        let (half_dt, dt) = (0.5 * self.run.dt, self.run.dt);
        let gdot = self.domain.shear_rate();
        let half_ly = 0.5 * self.domain.length()[1];
        let simd = simd::avx2_available();
        let n = self.xr.len();
        let block = self.spec.force_block_particles;
        let nb = n.div_ceil(block);
        let nr = self.balance.ranges.len() - 1;
        let halo = &self.halo;
        let run_range = |run: RangeRun<'_>| {
            let RangeRun { mut grains, stats } = run;
            if PASS != KICK_DRIFT {
                let (lo, hi) = (grains.first, grains.first + grains.vel.len());
                apply_halo(halo, nb, nr, block, lo, hi, grains.force);
            }
            // Last chunk first ("Sweep directions").
            for (k, s) in stats.iter_mut().enumerate().rev() {
                let (head, chunk) = grains.split(k * PARTICLE_CHUNK);
                grains = head;
                *s = particle_pass::<PASS>(simd, gdot, half_ly, half_dt, dt, chunk);
            }
        };
        let run = RangeRun {
            grains: GrainRun {
                first: 0,
                force: &mut self.force[..n],
                inv_mass: &self.inv_mass,
                vel: &mut self.vel,
                acc: &mut self.acc,
                xr: &mut self.xr,
                disp: &mut self.nl.disp,
            },
            stats: &mut self.drift_stats,
        };
        sweep_back(run, &self.balance.grains, parallel, true, &run_range);
        if PASS == GATHER_KICK_DRIFT {
            self.force_zero = true;
        }
        if PASS == GATHER || PASS == GATHER_KICK {
            return None;
        }
        let (mut max_disp, mut max_speed) = (0.0f64, 0.0f64);
        let mut bad = None;
        for s in self.drift_stats.iter() {
            max_disp = max_disp.max(s.max_disp);
            max_speed = max_speed.max(s.max_speed);
            if bad.is_none() {
                bad = s.bad;
            }
        }
        self.nl.record_step(max_disp, max_speed * dt);
        bad
    }

    fn advance<L: NormalLaw, const TRACK: bool>(&mut self, law: L, n: u64) -> Result<()> {
        if n == 0 {
            return Ok(());
        }
        let parallel = self.parallel();
        // The opening kick and drift of the first step; later ones are
        // fused into the closing pass of the step before.
        let mut drifted = self.particle_pass::<KICK_DRIFT>(parallel);
        let end = self.step + n;
        let r = loop {
            let next = self.step + 1;
            self.domain.set_time(next as f64 * self.run.dt);
            if let Some(i) = drifted {
                let i = self.perm[i];
                self.step = next;
                break Err(Error::NoConvergence(format!(
                    "step {next} (strain {:.4}): particle {i} has a non-finite position or velocity; the integration is unstable: try a smaller dt (a larger contact_time_fraction)",
                    self.strain()
                )));
            }
            self.step = next;
            if self
                .nl
                .needs_rebuild(self.run.shear_rate_per_s, self.run.dt)
            {
                if self.spec.adaptive_skin {
                    self.tune_skin();
                }
                self.rebuild(parallel);
            } else {
                self.update_shifts();
                if self
                    .nl
                    .needs_inner_filter(self.run.shear_rate_per_s, self.run.dt)
                {
                    self.nl
                        .filter_inner(&self.xr, &self.vel, &self.shift, parallel);
                }
            }
            let store = self.step == end;
            if let Err(e) = self.pair_forces::<L, TRACK>(law, parallel, store) {
                if !store {
                    // Leave consistent pair forces for `contacts()`; the same
                    // step evaluated again gives the same error.
                    let _ = self.pair_forces::<L, TRACK>(law, parallel, true);
                }
                break Err(e);
            }
            let chunks = self.xr.len().div_ceil(PARTICLE_CHUNK);
            self.contact_sums.add_step(&self.pair_stats[..chunks]);
            let sample = self.step % self.spec.sample_interval == 0;
            if self.step == end {
                self.particle_pass::<GATHER_KICK>(parallel);
                if sample {
                    let s = self.sample();
                    self.samples.push(s);
                }
                break Ok(());
            }
            if sample {
                self.particle_pass::<GATHER_KICK>(parallel);
                let s = self.sample();
                self.samples.push(s);
                drifted = self.particle_pass::<KICK_DRIFT>(parallel);
            } else {
                drifted = self.particle_pass::<GATHER_KICK_DRIFT>(parallel);
            }
        };
        self.publish();
        r
    }

    /// Advance `n` steps (sampling every `sample_interval` steps). Uses the
    /// current rayon pool; results are bit-identical for any thread count.
    pub fn step(&mut self, n: u64) -> Result<()> {
        let t0 = Instant::now();
        let threads = if self.parallel() {
            rayon::current_num_threads()
        } else {
            1
        };
        self.threads = self.threads.max(threads);
        let track = self.spec.track_contact_durations;
        let law = self.spec.law;
        let r = with_law!(law, l => if track {
            self.advance::<_, true>(l, n)
        } else {
            self.advance::<_, false>(l, n)
        });
        self.wall_seconds += t0.elapsed().as_secs_f64();
        r
    }

    /// Run until the strain `gdot t` reaches `strain` (step
    /// `ceil(strain / (gdot dt))`), calling `progress` about every 1 % of
    /// the way (and at the end); the callback may stop the run early with
    /// `ControlFlow::Break(())`. Fails, naming `shear_rate`, without shear.
    pub fn run_to_strain(
        &mut self,
        strain: f64,
        progress: impl FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<()> {
        let target = self.steps_to_strain(strain)?;
        self.run_to_step(target, strain, progress)
    }

    /// The step at which the strain reaches `strain`:
    /// `ceil(strain / (gdot dt))`. Fails, naming `shear_rate`, without
    /// shear, and naming `strain` when it is negative or not finite.
    pub fn steps_to_strain(&self, strain: f64) -> Result<u64> {
        let rate = self.run.shear_rate_per_s * self.run.dt;
        if rate.is_nan() || rate <= 0.0 {
            return Err(Error::invalid(
                "shear_rate",
                self.spec.shear_rate,
                "a shear rate > 0 to run to a strain",
            ));
        }
        crate::error::non_negative("strain", strain)?;
        self.run
            .steps_to_strain(strain)
            .ok_or_else(|| Error::invalid("strain", strain, "a finite number >= 0"))
    }

    /// Run until step `target` (nothing if already there), in batches of
    /// about 1 % of the remaining steps, calling `progress` after each
    /// (`target_strain` is what it reports as the goal); the callback may
    /// stop the run early with `ControlFlow::Break(())`. How the steps are
    /// split into calls does not change a bit of the result.
    pub fn run_to_step(
        &mut self,
        target: u64,
        target_strain: f64,
        mut progress: impl FnMut(Progress) -> ControlFlow<()>,
    ) -> Result<()> {
        let batch = (target.saturating_sub(self.step) / 100).clamp(1, 10_000);
        while self.step < target {
            let n = batch.min(target - self.step);
            self.step(n)?;
            let p = Progress {
                step: self.step,
                strain: self.strain(),
                target_strain,
            };
            if progress(p).is_break() {
                break;
            }
        }
        Ok(())
    }

    /// Run to the spec's target strain without progress reports.
    pub fn run(&mut self) -> Result<()> {
        self.run_to_strain(self.spec.strain, |_| ControlFlow::Continue(()))
    }

    /// A sample of the current state (stress, coordination, overlaps).
    fn sample(&mut self) -> Sample {
        // The working state: the peculiar velocity is continuous across the
        // sliding boundary, so unwrapped positions give the same u'.
        let p = &self.particles;
        let dom = &self.domain;
        let mut pk = [[0.0f64; 3]; 3];
        let mut fluct = 0.0;
        for ((r, v), m) in self.xr.iter().zip(&self.vel).zip(&self.mass) {
            let u = dom.peculiar_velocity(&[r[0], r[1], r[2]], v);
            for a in 0..3 {
                for b in 0..3 {
                    pk[a][b] += m * u[a] * u[b];
                }
            }
            fluct += 0.5 * m * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
        }
        // Contact part: averages over the steps since the previous sample.
        let acc = std::mem::take(&mut self.contact_sums);
        let per_step = 1.0 / acc.steps.max(1) as f64;
        let mut pc = acc.virial;
        for row in pc.iter_mut() {
            for c in row.iter_mut() {
                *c *= per_step;
            }
        }
        let mean_contacts = acc.contacts as f64 * per_step;
        let inv_v = 1.0 / self.run.volume;
        for a in 0..3 {
            for b in 0..3 {
                pk[a][b] *= inv_v;
                pc[a][b] *= inv_v;
            }
        }
        let d = self.run.mean_diameter;
        let s = Sample {
            step: self.step,
            time: self.time(),
            strain: self.strain(),
            kinetic: Stress::from_pressure_tensor(&pk),
            contact: Stress::from_pressure_tensor(&pc),
            contacts: mean_contacts,
            coordination: 2.0 * mean_contacts / p.len() as f64,
            mean_overlap_over_d: if acc.contacts > 0 {
                acc.overlap_sum / acc.contacts as f64 / d
            } else {
                0.0
            },
            max_overlap_over_d: acc.overlap_max / d,
            fluctuation_energy: fluct,
            ended_contacts: self.ended.count,
            ended_contact_steps: self.ended.steps,
        };
        self.ended = Ended::default();
        s
    }

    /// `1 / (rho D^2 gdot^2)`: Pa to the dimensionless stress tau*.
    pub fn stress_scale(&self) -> f64 {
        let d = self.run.mean_diameter;
        let g = self.run.shear_rate_per_s;
        1.0 / (self.spec.density * d * d * g * g)
    }

    /// The steady state of the dimensionless stress series so far: its start
    /// (MSER-5), the estimates of tau*_xy and tau*_yy and their correlation
    /// time; [`measure::SteadyStress::reached`] is the stopping rule of
    /// `run.target_relative_error`.
    pub fn steady_stress(&self) -> measure::SteadyStress {
        let scale = self.stress_scale();
        let xy: Vec<f64> = (self.samples.iter())
            .map(|s| (s.kinetic.xy + s.contact.xy) * scale)
            .collect();
        let yy: Vec<f64> = (self.samples.iter())
            .map(|s| (s.kinetic.yy + s.contact.yy) * scale)
            .collect();
        measure::SteadyStress::of(&xy, &yy)
    }

    /// Steady-state summary of the time series so far (see [`Summary`]).
    pub fn summary(&self) -> Summary {
        let scale = self.stress_scale();
        let all = &self.samples;
        let series = |f: &dyn Fn(&Sample) -> f64, from: usize| -> Vec<f64> {
            all[from..].iter().map(f).collect()
        };
        let stress = self.steady_stress();
        let start = stress.start;
        let est = |f: &dyn Fn(&Sample) -> f64| measure::estimate(&series(f, start));
        let steady = &all[start.min(all.len())..];
        let kin = |c: fn(&Stress) -> f64| est(&move |s: &Sample| c(&s.kinetic) * scale);
        let con = |c: fn(&Stress) -> f64| est(&move |s: &Sample| c(&s.contact) * scale);
        let tot =
            |c: fn(&Stress) -> f64| est(&move |s: &Sample| (c(&s.kinetic) + c(&s.contact)) * scale);
        let tau_yy = stress.tau_yy;
        let phi = self.spec.solid_fraction;
        let inertial = {
            let i = (phi / tau_yy.mean).sqrt();
            Estimate {
                mean: i,
                std_err: 0.5 * i * tau_yy.std_err / tau_yy.mean,
            }
        };
        let xy = series(&|s| (s.kinetic.xy + s.contact.xy) * scale, start);
        let yy = series(&|s| (s.kinetic.yy + s.contact.yy) * scale, start);
        let (durations, completed) = if self.spec.track_contact_durations {
            let a = series(&|s| s.ended_contact_steps as f64 * self.run.dt, start);
            let b = series(&|s| s.ended_contacts as f64, start);
            let completed: u64 = steady.iter().map(|s| s.ended_contacts).sum();
            let r = measure::ratio_estimate(&a, &b);
            let tc = self.run.contact_time_linear;
            (
                Some((
                    r,
                    Estimate {
                        mean: r.mean / tc,
                        std_err: r.std_err / tc,
                    },
                )),
                completed,
            )
        } else {
            (None, 0)
        };
        let s2 = self.spec.shear_rate * self.spec.shear_rate;
        let law = &self.spec.law;
        let n = self.particles.len();
        Summary {
            tau_xx: tot(|t| t.xx),
            tau_xx_kinetic: kin(|t| t.xx),
            tau_xx_contact: con(|t| t.xx),
            tau_yy,
            tau_yy_kinetic: kin(|t| t.yy),
            tau_yy_contact: con(|t| t.yy),
            tau_zz: tot(|t| t.zz),
            tau_zz_kinetic: kin(|t| t.zz),
            tau_zz_contact: con(|t| t.zz),
            tau_xy: stress.tau_xy,
            tau_xy_kinetic: kin(|t| t.xy),
            tau_xy_contact: con(|t| t.xy),
            coordination: est(&|s| s.coordination),
            contact_duration_s: durations.map(|d| d.0),
            contact_duration_over_tc: durations.map(|d| d.1),
            completed_contacts: completed,
            inertial_number: inertial,
            bulk_friction: measure::ratio_estimate(&xy, &yy),
            mean_overlap_over_d: est(&|s| s.mean_overlap_over_d),
            max_overlap_over_d: est(&|s| s.max_overlap_over_d),
            deformation_estimate: Estimate {
                mean: s2 * tau_yy.mean,
                std_err: s2 * tau_yy.std_err,
            },
            steady_start_strain: steady.first().map_or(f64::NAN, |s| s.strain),
            steady_samples: steady.len(),
            samples: all.len(),
            solid_fraction: phi,
            shear_rate: self.spec.shear_rate,
            shear_rate_per_s: self.run.shear_rate_per_s,
            law: LawParameters {
                name: law.name(),
                k: law.stiffness(),
                c: law.damping(),
                alpha: law.alpha(),
                beta: law.beta(),
                tension: self.spec.tension.name(),
            },
            dt: self.run.dt,
            contact_time_linear: self.run.contact_time_linear,
            n_particles: n,
            seed: self.spec.seed,
            box_length: self.run.box_length,
            mean_diameter: self.run.mean_diameter,
            density: self.spec.density,
            strain: self.strain(),
            packing: self.packing,
            steps: self.step,
            wall_seconds: self.wall_seconds,
            particle_steps_per_second: if self.wall_seconds > 0.0 {
                n as f64 * self.step as f64 / self.wall_seconds
            } else {
                0.0
            },
            threads: self.threads,
            neighbor_rebuilds: self.nl.rebuilds(),
            skin_over_d: self.nl.skin() / self.run.mean_diameter,
        }
    }

    /// The spec this simulation was built from.
    pub fn spec(&self) -> &SimulationSpec {
        &self.spec
    }

    /// Derived run parameters (dt, gdot, N, ...).
    pub fn parameters(&self) -> &RunParameters {
        &self.run
    }

    /// What the packing generator reached.
    pub fn packing(&self) -> &PackingReport {
        &self.packing
    }

    /// Number of particles.
    pub fn n_particles(&self) -> usize {
        self.particles.len()
    }

    /// Steps taken.
    pub fn steps(&self) -> u64 {
        self.step
    }

    /// Time `step dt` (s).
    pub fn time(&self) -> f64 {
        self.step as f64 * self.run.dt
    }

    /// Strain `gdot t`.
    pub fn strain(&self) -> f64 {
        self.run.shear_rate_per_s * self.time()
    }

    /// The Lees–Edwards geometry at the current time.
    pub fn domain(&self) -> &LeesEdwards {
        &self.domain
    }

    /// Particle state (struct of arrays).
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Positions (m), inside the primary box.
    pub fn positions(&self) -> &[[f64; 3]] {
        &self.particles.position
    }

    /// Velocities (m/s), laboratory frame.
    pub fn velocities(&self) -> &[[f64; 3]] {
        &self.particles.velocity
    }

    /// Radii (m).
    pub fn radii(&self) -> &[f64] {
        &self.particles.radius
    }

    /// Masses (kg).
    pub fn masses(&self) -> &[f64] {
        &self.particles.mass
    }

    /// The measured time series.
    pub fn samples(&self) -> &[Sample] {
        &self.samples
    }

    /// Neighbour-list builds so far.
    pub fn neighbor_rebuilds(&self) -> u64 {
        self.nl.rebuilds()
    }

    /// Listed pairs of the Verlet list in use (the inner list, if any).
    pub fn neighbor_pairs(&self) -> usize {
        self.nl.pairs().len()
    }

    /// Pairs of the cell build's list: [`neighbor_pairs`](Self::neighbor_pairs)
    /// unless an inner list is in use ([`SimulationSpec::inner_skin`]).
    pub fn outer_neighbor_pairs(&self) -> usize {
        self.nl.outer_pairs()
    }

    /// Inner-list filters so far (those at builds included; 0 without one).
    pub fn inner_filters(&self) -> u64 {
        self.nl.inner_filters()
    }

    /// The touching pairs with their overlaps, branch vectors and forces
    /// (forces from the last evaluation, at the current positions).
    pub fn contacts(&self) -> Vec<Contact> {
        let p = &self.particles;
        let clamped = self.spec.tension == Tension::Clamped;
        let mut out = Vec::new();
        for (pair, f) in self.nl.pairs().iter().zip(&self.f_pair) {
            let (i, j) = (
                self.perm[pair[0] as usize] as usize,
                self.perm[pair[1] as usize] as usize,
            );
            // Public ids: i < j, branch and force seen from i.
            let (i, j, f) = if i < j {
                (i, j, *f)
            } else {
                (j, i, [-f[0], -f[1], -f[2]])
            };
            let (d, _) = self.domain.separation(&p.position[i], &p.position[j]);
            let dist = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let x = p.radius[i] + p.radius[j] - dist;
            if x > 0.0 && !(clamped && f[0] * d[0] + f[1] * d[1] + f[2] * d[2] <= 0.0) {
                out.push(Contact {
                    i,
                    j,
                    overlap: x,
                    branch: d,
                    force: f,
                });
            }
        }
        out.sort_unstable_by_key(|c| (c.i, c.j));
        out
    }

    /// Total momentum (kg m/s).
    pub fn momentum(&self) -> [f64; 3] {
        self.particles.momentum()
    }

    /// Kinetic and elastic energy (J).
    pub fn energy(&self) -> Energy {
        let law = self.spec.law;
        let elastic = self
            .contacts()
            .iter()
            .map(|c| law.elastic_energy(c.overlap))
            .sum();
        Energy {
            kinetic: self.particles.kinetic_energy(),
            elastic,
        }
    }

    /// Replace all velocities (m/s) and recompute the forces (the damping
    /// depends on them). Fails, naming `velocities`, on a wrong length or a
    /// non-finite value.
    pub fn set_velocities(&mut self, velocities: &[[f64; 3]]) -> Result<()> {
        if velocities.len() != self.particles.len()
            || velocities.iter().flatten().any(|v| !v.is_finite())
        {
            return Err(Error::InvalidParameter {
                name: "velocities",
                value: format!("{} vectors", velocities.len()),
                allowed: "one finite velocity per particle",
            });
        }
        self.particles.velocity.copy_from_slice(velocities);
        self.refresh_forces()
    }

    /// Translate every particle by `delta` (m) and bring it back into the box
    /// with the Lees–Edwards rules (a particle crossing y = 0/Ly gets the
    /// offset shift and the velocity jump), then recompute the forces. The
    /// physics is invariant under this (a test of the boundary).
    pub fn translate(&mut self, delta: [f64; 3]) -> Result<()> {
        if delta.iter().any(|d| !d.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "delta",
                value: format!("{delta:?}"),
                allowed: "a finite displacement",
            });
        }
        let dom = self.domain;
        for (r, v) in self
            .particles
            .position
            .iter_mut()
            .zip(self.particles.velocity.iter_mut())
        {
            for k in 0..3 {
                r[k] += delta[k];
            }
            dom.periodize(r, v);
        }
        self.refresh_forces()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// [`contact_births`] gives the births and ended contacts of a pair by
    /// pair merge of the hits with the births (the scheme before round 19),
    /// and keeps the flags equal to what the births say:
    /// out of reach ends a contact; within reach (unclamped) keeps it or
    /// starts one at this step; clamped leaves the pairs within reach to the
    /// force pass.
    #[test]
    fn contact_births_agree_with_a_pair_by_pair_merge() {
        fn merge(
            births: &mut [u64],
            start: usize,
            hits: &[u32],
            step: u64,
            clamp: bool,
        ) -> (u64, u64) {
            let (mut ended, mut steps, mut h) = (0, 0, 0);
            for (k, b) in births.iter_mut().enumerate() {
                let hit = h < hits.len() && hits[h] as usize == start + k;
                h += hit as usize;
                if !hit {
                    if *b != NO_CONTACT {
                        ended += 1;
                        steps += step - *b;
                    }
                    *b = NO_CONTACT;
                } else if !clamp && *b == NO_CONTACT {
                    *b = step;
                }
            }
            (ended, steps)
        }
        let mut rng = Rng::new(19);
        let mut changed = [0usize; 2];
        for trial in 0..400 {
            let clamp = trial % 2 == 1;
            let start = rng.below(3 * PAIR_BLOCK);
            let len = rng.below(PAIR_BLOCK + 1);
            let step = 1000 + rng.below(1000) as u64;
            let births: Vec<u64> = (0..len)
                .map(|_| {
                    if rng.uniform() < 0.5 {
                        NO_CONTACT
                    } else {
                        rng.below(1000) as u64
                    }
                })
                .collect();
            let hits: Vec<u32> = (0..len)
                .filter(|_| rng.uniform() < 0.45)
                .map(|k| (start + k) as u32)
                .collect();
            let (mut a, mut b) = (births.clone(), births.clone());
            let flags =
                |v: &[u64]| -> Vec<u8> { v.iter().map(|&t| (t != NO_CONTACT) as u8).collect() };
            let mut touch = flags(&a);
            let run = Births {
                step: &mut a,
                touch: &mut touch,
            };
            let got = if clamp {
                contact_births::<true>(run, start, &hits, step)
            } else {
                contact_births::<false>(run, start, &hits, step)
            };
            let want = merge(&mut b, start, &hits, step, clamp);
            assert_eq!(got, want, "trial {trial}");
            assert_eq!(a, b, "trial {trial}");
            // The flags still say which pairs have a birth.
            assert_eq!(touch, flags(&a), "trial {trial}");
            changed[clamp as usize] += (a != births) as usize;
        }
        // Both variants were exercised on blocks whose births changed.
        assert!(changed[0] > 150 && changed[1] > 150, "{changed:?}");
    }

    /// The AVX2 "gather, kick, kick, drift" pass ([`simd::gather_kick_drift`])
    /// and the scalar loop of [`particle_pass`] give the same bits, and both
    /// leave the forces they read at +0.0.
    #[test]
    fn the_four_wide_particle_pass_gives_the_scalar_bits() {
        if !simd::avx2_available() {
            return;
        }
        let n = 300;
        let mut seed = 7u64;
        let mut u = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut force: Vec<[f64; 3]> = (0..n).map(|_| [u(), u(), u()]).collect();
        let inv_mass: Vec<f64> = (0..n).map(|_| 1.0 + u()).collect();
        let vel: Vec<[f64; 3]> = (0..n).map(|_| [u(), u(), u()]).collect();
        let xr: Vec<[f64; 4]> = (0..n).map(|_| [u(), u(), u(), 0.5 + u()]).collect();
        let disp: Vec<[f64; 3]> = (0..n).map(|_| [u(), u(), u()]).collect();
        let run = |simd: bool, force: &[[f64; 3]]| {
            let (mut v, mut a, mut x, mut d) =
                (vel.clone(), vec![[0.0; 3]; n], xr.clone(), disp.clone());
            let mut f = force.to_vec();
            let c = GrainRun {
                first: 0,
                force: &mut f,
                inv_mass: &inv_mass,
                vel: &mut v,
                acc: &mut a,
                xr: &mut x,
                disp: &mut d,
            };
            let st = particle_pass::<GATHER_KICK_DRIFT>(simd, 0.7, 0.3, 1e-3, 2e-3, c);
            assert!(f.iter().flatten().all(|e| e.to_bits() == 0), "forces left");
            let bits: Vec<u64> = v
                .iter()
                .chain(&a)
                .chain(&d)
                .flatten()
                .chain(x.iter().flatten())
                .map(|e| e.to_bits())
                .collect();
            (bits, st.max_disp.to_bits(), st.bad)
        };
        let fine = run(true, &force);
        assert_eq!(fine, run(false, &force));
        assert_eq!(fine.2, None);
        // A non-finite force makes its particle's drift non-finite: both
        // passes report that particle.
        force[137][1] = f64::INFINITY;
        force[200][2] = f64::NAN;
        let bad = run(true, &force);
        assert_eq!(bad.2, Some(137));
        assert_eq!(bad.2, run(false, &force).2);
    }

    /// In blocks of 128 particles on four threads (four ranges) a sheared
    /// box uses every way a pair force reaches its second grain: direct
    /// pairs into the next block, direct pairs left to the incoming pass of
    /// the next range, and halo entries (periodic and Lees-Edwards images);
    /// the forces then sum to zero (Newton's third law) and are the grains'
    /// mass times acceleration.
    #[test]
    fn forces_reach_grains_directly_by_the_incoming_pass_and_by_halo_entries() {
        let mut spec = SimulationSpec::paper(Law::Linear(
            crate::contact::Linear::new(1.0e4, 0.52).unwrap(),
        ));
        spec.box_size = [8.0; 3];
        spec.shear_rate = 0.1;
        spec.force_block_particles = 128;
        spec.parallel_min_particles = 0;
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(4)
            .build()
            .unwrap();
        let sim = pool.install(|| {
            let mut sim = Simulation::new(spec).unwrap();
            sim.step(20).unwrap();
            sim
        });
        let (n, block) = (sim.n_particles(), 128);
        let nb = n.div_ceil(block);
        assert!(nb >= 4, "{nb} blocks");
        assert!(sim.balance.ranges.len() >= 4, "{:?}", sim.balance.ranges);
        let halo: usize = sim.halo.iter().map(Vec::len).sum();
        let (mut next, mut incoming) = (0, 0);
        for &[i, j] in sim.nl.pairs() {
            let (i, j) = (i as usize, j as usize);
            if j / block == i / block + 1 {
                next += 1;
                incoming += sim.balance.ranges[1..].iter().any(|&b| i < b && b <= j) as usize;
            }
        }
        println!(
            "{nb} blocks, ranges {:?}: {next} pairs into the next block, {incoming} of them incoming, {halo} halo entries",
            sim.balance.ranges
        );
        assert!(halo > 0 && next > incoming && incoming > 0);
        // After the closing pass (it does not clear the forces) `force`
        // holds the complete forces, halo entries subtracted.
        let mut total = [0.0f64; 3];
        let mut scale = 0.0f64;
        for (i, f) in sim.force.iter().enumerate() {
            let ma: [f64; 3] = std::array::from_fn(|d| sim.acc[i][d] / sim.inv_mass[i]);
            for d in 0..3 {
                assert!(
                    (f[d] - ma[d]).abs() <= 1e-12 * f[d].abs().max(1e-30),
                    "{f:?} {ma:?}"
                );
            }
            (0..3).for_each(|d| total[d] += f[d]);
            scale += f[0].abs() + f[1].abs() + f[2].abs();
        }
        assert!(
            total.iter().all(|t| t.abs() < 1e-12 * scale),
            "{total:?} of {scale:e}"
        );
    }

    /// The cut gives each range as many pairs, the first range `extra`
    /// more; it cuts once per list and thread count, the extra work taken
    /// from the last cut's incoming pairs. The particle passes' ranges hold
    /// as many chunks.
    #[test]
    fn a_cut_gives_each_range_as_many_pairs_and_the_first_its_extra() {
        let n = 64 * PARTICLE_CHUNK;
        let row_start: Vec<u32> = (0..=n as u32).map(|i| 4 * i).collect();
        let mut b = Vec::new();
        row_ranges(&row_start, n, 4, 0, &mut b);
        assert_eq!(b, [0, n / 4, n / 2, 3 * n / 4, n]);
        // Range 0 has `extra` pairs more than the others' own rows: (W, W
        // - e, W - e, W - e) with 4 W - 3 e the pairs.
        let e = 4 * (4 * PARTICLE_CHUNK) as u64;
        row_ranges(&row_start, n, 4, e, &mut b);
        assert_eq!(b[1], n / 4 + 3 * PARTICLE_CHUNK, "{b:?}");
        // More ranges than chunks: one per chunk.
        row_ranges(&row_start, 3 * PARTICLE_CHUNK, 8, 0, &mut b);
        assert_eq!(b, [0, 128, 256, 384]);

        let mut bal = Balance::new(n);
        assert!(bal.recut((1, 0, 2), &row_start, n, 2));
        assert!(!bal.recut((1, 0, 2), &row_start, n, 2), "cut once per list");
        assert_eq!(
            (&bal.ranges[..], bal.incoming.len()),
            (&[0, n / 2, n][..], 2)
        );
        // Range 1 had 2 * 4 * 128 incoming pairs: the next cut gives range
        // 0 a chunk more.
        let e = bal.incoming[1].edit();
        e.pair.resize(2 * 4 * PARTICLE_CHUNK, [0, 1]);
        e.code.resize(2 * 4 * PARTICLE_CHUNK, 0);
        drop(e);
        assert!(bal.recut((1, 1, 2), &row_start, n, 2));
        assert_eq!(bal.ranges, [0, n / 2 + PARTICLE_CHUNK, n]);
        assert!(bal.recut((1, 1, 4), &row_start, n, 4), "a new thread count");
        assert_eq!(bal.ranges.len(), 5);
        // The particle passes: as many whole chunks per range, whatever the
        // pairs.
        assert_eq!(bal.grains, [0, n / 4, n / 2, 3 * n / 4, n]);
        let mut g = Vec::new();
        grain_ranges(10 * PARTICLE_CHUNK + 5, 3, &mut g);
        assert_eq!(
            g,
            [
                0,
                3 * PARTICLE_CHUNK,
                7 * PARTICLE_CHUNK,
                10 * PARTICLE_CHUNK + 5
            ]
        );
        grain_ranges(2 * PARTICLE_CHUNK, 8, &mut g);
        assert_eq!(g, [0, PARTICLE_CHUNK, 2 * PARTICLE_CHUNK]);
        grain_ranges(5, 2, &mut g);
        assert_eq!(g, [0, 5]);
    }

    /// The skin walk: a trial ends every `SKIN_TRIAL_BUILDS` builds; the
    /// skin keeps its direction while the cost falls, turns when it rises,
    /// and stays within its bounds.
    #[test]
    fn the_skin_walks_downhill_and_turns_when_the_cost_rises() {
        let mut t = SkinTuner::new();
        let trial = |t: &mut SkinTuner, steps: u64, pairs: usize, skin: f64| {
            let mut out = None;
            for _ in 0..SKIN_TRIAL_BUILDS {
                out = t.next_skin(steps, pairs, 100, skin, 0.05, 1.0);
            }
            out.unwrap()
        };
        // First trial: no previous cost, grow.
        let s1 = trial(&mut t, 10, 500, 0.2);
        assert_eq!(s1, 0.2 * SKIN_STEP);
        // Cost 5 + 12 = 17 per particle-step, then cheaper (7 + 6 = 13): keep growing.
        assert_eq!(t.prev_cost, 5.0 + 120.0 / 10.0);
        let s2 = trial(&mut t, 20, 700, s1);
        assert_eq!(s2, s1 * SKIN_STEP);
        // Dearer (9 + 6 = 15 > 13): turn back.
        let s3 = trial(&mut t, 20, 900, s2);
        assert_eq!(s3, s2 / SKIN_STEP);
        // At a bound the skin stays.
        let mut t = SkinTuner::new();
        assert_eq!(trial(&mut t, 10, 500, 0.99), 1.0);
        assert_eq!(trial(&mut t, 10, 400, 1.0), 1.0);
    }
}
