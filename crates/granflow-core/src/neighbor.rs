//! Neighbour search for the sheared periodic box: linked cells (flat arrays)
//! and a half Verlet list with a skin, rebuilt only when the motion since the
//! last build could have brought an unlisted pair into contact.
//!
//! # Linked cells under the sliding boundary
//! The box is cut into `n_x x n_y x n_z` cells of side `w >= r_cut`,
//! `r_cut = 2 R_max + skin`. Particles are counting-sorted by cell into
//! `cell_sorted` with `cell_start` offsets (no `Vec<Vec<_>>`). A particle in
//! cell `(c_x, c_y, c_z)` finds its interior neighbours in the 3 x 3 x 3 block
//! around it. Across the sliding boundary the neighbouring layer is shifted by
//! the offset `delta`: with `s = floor(delta / w_x)`,
//! * above the top layer (image `k = +1`, displaced by `+delta`): layer 0,
//!   columns `c_x - s - 2 ..= c_x - s + 1`;
//! * below the bottom layer (image `k = -1`, displaced by `-delta`): layer
//!   `n_y - 1`, columns `c_x + s - 1 ..= c_x + s + 2`;
//!
//! one extra column because `delta` is not a multiple of `w_x`. Each stencil
//! entry is a cell together with the image code ([`ImageCode`]) that brings
//! it next to the central cell (`m = floor(column / n_x)`, `n = floor(layer_z / n_z)`),
//! so the build computes `r_i - r_j - S` without a minimum-image search; the
//! image within the cut-off is unique (sides >= 2 r_cut), hence the one
//! [`LeesEdwards::separation`] picks. Duplicate entries (boxes only a few
//! cells wide) are removed, so every pair closer than `r_cut` by the minimum
//! image is found exactly once from its lower index. When the particles are
//! numbered in cell order (the engine sorts them at every build), cells of
//! lower index hold only `j < i` and are skipped whole.
//!
//! # Verlet list and the rebuild criterion
//! The list holds every pair `i < j` with `|r_ij| < R_i + R_j + skin`, grouped
//! by `i` (rows sorted by `j`). Forces always use the current minimum image,
//! so the list stays valid while the offset slides.
//!
//! Each particle carries its non-affine displacement since the last build,
//! `D_i = sum_steps (v_i^(n+1/2) - gdot (y_i^n - Ly/2) x̂) dt`, the integral
//! of its peculiar velocity (continuous across the sliding boundary). For a
//! pair (with the image of j that the minimum image selects, including pairs
//! across y = 0/Ly, whose image moves at `+-gdot Ly` exactly as the affine
//! field there), the velocity-Verlet drift gives exactly
//!
//! ```text
//! r_ij(t) - r_ij(0) = D_i - D_j + x̂ gdot dt sum_n dy_ij^n .
//! ```
//!
//! With `M` the running maximum of `max_i |D_i|` since the build, `|D_i - D_j| <= 2M`
//! and `|dy_ij^n - dy_ij(t)| <= 2M`. A pair that is in contact at `t` has
//! `|dy_ij(t)| <= R_i + R_j <= 2 R_max`, so along the way `|dy_ij^n| <= 2 R_max + 4M`,
//! and it moved by at most
//!
//! ```text
//! |r_ij(t) - r_ij(0)| <= 2M + gdot t (2 R_max + 4M) .
//! ```
//!
//! An unlisted pair started at `|r_ij(0)| >= R_i + R_j + skin`, so no contact
//! can be missed while this bound stays `<= skin`; the engine rebuilds on the
//! first step where it exceeds `skin` (before evaluating forces). Without shear
//! it reduces to the classical `2 max |D| > skin`.
//!
//! # Inner list
//! With an inner skin `s_in < skin` ([`NeighborList::set_inner_skin`]) the
//! cell build's list (the *outer* list) is kept aside and the kernels use
//! the *inner* list: the outer pairs with `|r_ij| < R_i + R_j + s_in`, in
//! the same order, plus every pair flagged as touching (contact births).
//! It is filtered again from the outer list (a pass over its pairs, no
//! cells) whenever the same bound, counted from the inner filter, exceeds
//! `s_in`: `2M' + gdot t' (2 R_max + 4M') > s_in`, with `t'` the time since
//! the filter and `M' = sum_steps max_i |v_i - gdot (y_i - Ly/2) x̂| dt`, which
//! bounds every `|D_i(t) - D_i(t')|` (the outer criterion keeps its own `M`
//! and is unchanged). The pairs within reach are the same, in the same
//! order, with or without the inner list, so the forces, the statistics and
//! every result are the same bits; only the work per step changes (fewer
//! pairs tested per step, a filter every few steps).

use crate::domain::LeesEdwards;
use crate::engine::IMAGE_TABLE;
use crate::error::{Error, Result};
use crate::simd::PairList;

/// Birth step of a pair that is not in contact.
pub const NO_CONTACT: u64 = u64::MAX;

/// Contacts that disappeared from the list at a rebuild while still
/// flagged as touching (cannot happen for pairs still touching; kept for safety).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Ended {
    /// Number of completed contacts.
    pub count: u64,
    /// Sum of their durations in steps.
    pub steps: u64,
}

/// Linked cells plus a half Verlet list with a skin (see the module docs).
#[derive(Debug, Clone)]
pub struct NeighborList {
    skin: f64,
    r_max: f64,
    ncell: [usize; 3],
    cell_w: [f64; 3],
    cell_start: Vec<u32>,
    cell_sorted: Vec<u32>,
    cell_of: Vec<u32>,
    /// `cell_of`, `cell_start` and `cell_sorted` describe the positions
    /// the next build gets (set by [`cells_follow_renumbering`](Self::cells_follow_renumbering)):
    /// the build then skips its own counting sort.
    cells_current: bool,
    /// The listed pairs and the image code of each ([`ImageCode`]), fixed
    /// between builds, with a bound on their indices (checked once per
    /// change, not per step).
    pub(crate) list: PairList,
    pub(crate) row_start: Vec<u32>,
    pub(crate) birth: Vec<u64>,
    /// Offset `delta` (m) of the domain at the last build.
    pub(crate) build_offset: f64,
    track: bool,
    old_pair: Vec<[u32; 2]>,
    old_birth: Vec<u64>,
    old_row_start: Vec<u32>,
    row_buf: Vec<u32>,
    stencil_cells: Vec<[u32; 36]>,
    /// Image code of each stencil entry (the same cell may appear with
    /// several images in boxes only a few cells wide).
    stencil_codes: Vec<[u8; 36]>,
    stencil_len: Vec<u8>,
    stencil_shift: i64,
    /// Positions and radii in cell order (sequential candidate loads).
    sorted_xr: Vec<[f64; 4]>,
    /// Scratch positions and radii of the public [`rebuild`](Self::rebuild).
    scratch_xr: Vec<[f64; 4]>,
    /// Per-chunk row buffers of the parallel build: `(j << 8) | code`.
    chunk_rows: Vec<Vec<u64>>,
    chunk_counts: Vec<Vec<u32>>,
    pub(crate) disp: Vec<[f64; 3]>,
    max_disp: f64,
    steps_since: u64,
    rebuilds: u64,
    /// The requested inner skin (m), if any (module docs, "Inner list").
    inner_skin: Option<f64>,
    /// The outer list while the inner one is in use.
    inner: Inner,
}

/// The outer list and the inner list's bookkeeping (module docs, "Inner
/// list"); `active` is false when `list` is the cell build's list itself.
#[derive(Debug, Clone, Default)]
struct Inner {
    active: bool,
    /// The skin (m) of the inner list in use.
    skin: f64,
    outer: PairList,
    outer_row_start: Vec<u32>,
    /// Index in `outer` of each pair of the inner list.
    of: Vec<u32>,
    /// The previous filter's `of`, births and row starts (buffers).
    old_of: Vec<u32>,
    old_birth: Vec<u64>,
    old_row_start: Vec<u32>,
    /// Per-chunk output of the filter.
    chunks: Vec<FilterOut>,
    /// `M'` (m): the summed largest step displacements since the filter.
    path: f64,
    steps: u64,
    filters: u64,
    /// Filters since the last build; the steps and filters of the build
    /// interval before it (None before the first build).
    epoch_filters: u64,
    last_epoch: Option<(u64, u64)>,
}

/// Fewest steps an inner list must last between filters to be used: a
/// filter costs about 1.6 pass-1 tests per outer pair (callgrind, paper
/// scene), and the inner list saves about 30 % of the tests, so it pays
/// from about 5 steps per filter; 8 leaves a margin (docs/performance.md,
/// round 9).
pub const INNER_MIN_STEPS: f64 = 8.0;

/// One chunk of rows of the inner filter: the kept outer pairs (index and
/// birth) and the pairs per row.
#[derive(Debug, Clone, Default)]
struct FilterOut {
    of: Vec<u32>,
    birth: Vec<u64>,
    counts: Vec<u32>,
}

/// One chunk's share of the inner list being concatenated: its filter
/// output, the index of its first pair and the slices it fills.
struct FilterCopy<'a> {
    out: &'a FilterOut,
    first: u32,
    pair: &'a mut [[u32; 2]],
    code: &'a mut [u8],
    of: &'a mut [u32],
    birth: &'a mut [u64],
    /// `row_start[i + 1]` for the chunk's rows `i`.
    starts: &'a mut [u32],
}

/// The cell `[c_x, c_y, c_z]` of position `p` (inside the box) in a grid of
/// `ncell` cells of sides `cell_w` (a point on the upper face stays in the
/// last cell).
#[inline]
fn cell_index(cell_w: [f64; 3], ncell: [usize; 3], p: &[f64; 4]) -> [usize; 3] {
    let mut c = [0usize; 3];
    for k in 0..3 {
        let v = (p[k] / cell_w[k]).floor();
        c[k] = if v > 0.0 {
            (v as usize).min(ncell[k] - 1)
        } else {
            0
        };
    }
    c
}

/// The flat index of cell `c` (x slowest, z fastest: the cell order).
/// [`cell_of_flat`] is its inverse; the particles are sorted by this index
/// and the build relies only on these two functions for the order.
#[inline]
fn flat_cell(ncell: [usize; 3], c: [usize; 3]) -> usize {
    (c[0] * ncell[1] + c[1]) * ncell[2] + c[2]
}

/// The cell `[c_x, c_y, c_z]` of flat index `f` (the inverse of [`flat_cell`]).
#[inline]
fn cell_of_flat(ncell: [usize; 3], f: usize) -> [usize; 3] {
    let [_, ny, nz] = ncell;
    [f / (ny * nz), (f / nz) % ny, f % nz]
}

/// Whether `order[k] == k` for every `k` (with `parallel` on the rayon pool).
pub(crate) fn is_identity(order: &[u32], parallel: bool) -> bool {
    use rayon::prelude::*;
    if parallel {
        order.par_iter().enumerate().all(|(k, &o)| k == o as usize)
    } else {
        order.iter().enumerate().all(|(k, &o)| k == o as usize)
    }
}

/// `dst = [src[order[0]], src[order[1]], ..]` (its old contents dropped,
/// its capacity kept; with `parallel` on the rayon pool): the gather of a
/// renumbering, `order[k]` the old index of new element `k`.
pub(crate) fn gather_into<T: Copy + Send + Sync>(
    dst: &mut Vec<T>,
    src: &[T],
    order: &[u32],
    parallel: bool,
) {
    use rayon::prelude::*;
    dst.clear();
    if parallel {
        dst.par_extend(order.par_iter().map(|&o| src[o as usize]));
    } else {
        dst.extend(order.iter().map(|&o| src[o as usize]));
    }
}

/// Split the first `len` elements off `s` (which keeps the rest).
fn take_front<'a, T>(s: &mut &'a mut [T], len: usize) -> &'a mut [T] {
    let (front, rest) = std::mem::take(s).split_at_mut(len);
    *s = rest;
    front
}

/// What the inner filter reads (module docs, "Inner list").
struct FilterCtx<'a> {
    /// The outer list against the particles.
    input: crate::simd::PairInput<'a, ()>,
    outer_row_start: &'a [u32],
    /// The inner list before (outer indices, births, row starts).
    old_row_start: &'a [u32],
    old_of: &'a [u32],
    old_birth: &'a [u64],
    skin: f64,
    track: bool,
    simd: bool,
}

impl FilterCtx<'_> {
    /// The outer pairs of `rows` within `R_i + R_j + s_in`
    /// ([`crate::simd::reach_hits_padded`]) or flagged as touching in the
    /// inner list before, in order, with their births.
    fn rows(&self, rows: std::ops::Range<usize>, out: &mut FilterOut) {
        use crate::engine::PAIR_BLOCK;
        out.of.clear();
        out.birth.clear();
        let (o0, o1) = (
            self.outer_row_start[rows.start] as usize,
            self.outer_row_start[rows.end] as usize,
        );
        let old_end = self.old_row_start[rows.end] as usize;
        let mut at = self.old_row_start[rows.start] as usize;
        // The old inner pairs before outer pair `q` (not within the padded
        // reach): kept while flagged as touching.
        let keep_before = |q: usize, out: &mut FilterOut, at: &mut usize| {
            while *at < old_end && (self.old_of[*at] as usize) < q {
                if self.old_birth[*at] != NO_CONTACT {
                    out.of.push(self.old_of[*at]);
                    out.birth.push(self.old_birth[*at]);
                }
                *at += 1;
            }
        };
        let mut hits = [0u32; PAIR_BLOCK];
        let mut start = o0;
        while start < o1 {
            let end = (start + PAIR_BLOCK).min(o1);
            let n = crate::simd::reach_hits_padded(
                self.simd,
                &self.input,
                start..end,
                self.skin,
                &mut hits,
            );
            if self.track {
                for &q in &hits[..n] {
                    keep_before(q as usize, out, &mut at);
                    let mut born = NO_CONTACT;
                    if at < old_end && self.old_of[at] == q {
                        born = self.old_birth[at];
                        at += 1;
                    }
                    out.of.push(q);
                    out.birth.push(born);
                }
                keep_before(end, out, &mut at);
            } else {
                out.of.extend_from_slice(&hits[..n]);
            }
            start = end;
        }
        let (pairs, _) = self.input.pairs();
        out.counts.clear();
        out.counts.resize(rows.len(), 0);
        for &o in &out.of {
            out.counts[pairs[o as usize][0] as usize - rows.start] += 1;
        }
    }
}

impl NeighborList {
    /// An empty list for `n` particles of radius at most `r_max` (m) with
    /// `skin` (m), cells sized for `domain`. `track_contacts` keeps a birth
    /// step per pair (contact durations). Fails, naming `box_size`, when a
    /// side is shorter than `2 r_cut`, `r_cut = 2 r_max + skin`, for which the
    /// minimum image would not be unique.
    pub fn new(
        n: usize,
        r_max: f64,
        skin: f64,
        domain: &LeesEdwards,
        track_contacts: bool,
    ) -> Result<Self> {
        if n > u32::MAX as usize / 2 {
            return Err(Error::InvalidParameter {
                name: "box_size",
                value: format!("{n} particles"),
                allowed: "at most 2^31 particles",
            });
        }
        let (ncell, cell_w) = Self::cell_grid(r_max, skin, domain)?;
        let total = ncell[0] * ncell[1] * ncell[2];
        Ok(NeighborList {
            skin,
            r_max,
            ncell,
            cell_w,
            cell_start: vec![0; total + 1],
            cell_sorted: vec![0; n],
            cell_of: vec![0; n],
            cells_current: false,
            list: PairList::default(),
            row_start: vec![0; n + 1],
            birth: Vec::new(),
            build_offset: 0.0,
            track: track_contacts,
            old_pair: Vec::new(),
            old_birth: Vec::new(),
            old_row_start: vec![0; n + 1],
            row_buf: Vec::new(),
            stencil_cells: vec![[0; 36]; total],
            stencil_codes: vec![[0; 36]; total],
            stencil_len: vec![0; total],
            stencil_shift: -1,
            sorted_xr: vec![[0.0; 4]; n],
            scratch_xr: Vec::new(),
            chunk_rows: Vec::new(),
            chunk_counts: Vec::new(),
            disp: vec![[0.0; 3]; n],
            max_disp: 0.0,
            steps_since: 0,
            rebuilds: 0,
            inner_skin: None,
            inner: Inner::default(),
        })
    }

    /// Skin (m).
    pub fn skin(&self) -> f64 {
        self.skin
    }

    /// The largest skin (m) for which every side of `domain` is at least
    /// twice the cut-off `2 R_max + skin` (unique minimum image).
    pub fn max_skin(&self, domain: &LeesEdwards) -> f64 {
        let l = domain.length();
        0.5 * l[0].min(l[1]).min(l[2]) - 2.0 * self.r_max
    }

    /// Change the skin (m) before a rebuild: the cells are resized for the
    /// new cut-off, and the current list stays until the next
    /// [`rebuild_packed`](Self::rebuild_packed) (which must follow: the
    /// rebuild criterion uses the new skin). Fails like [`new`](Self::new)
    /// above [`max_skin`](Self::max_skin).
    pub fn set_skin(&mut self, skin: f64, domain: &LeesEdwards) -> Result<()> {
        let (ncell, cell_w) = Self::cell_grid(self.r_max, skin, domain)?;
        self.skin = skin;
        if ncell != self.ncell {
            let total = ncell[0] * ncell[1] * ncell[2];
            self.cell_start = vec![0; total + 1];
            self.stencil_cells = vec![[0; 36]; total];
            self.stencil_codes = vec![[0; 36]; total];
            self.stencil_len = vec![0; total];
        }
        self.ncell = ncell;
        self.cell_w = cell_w;
        // Recompute the stencils at the next build.
        self.stencil_shift = -1;
        Ok(())
    }

    /// Cells per side and their widths (m) for cut-off `2 r_max + skin`;
    /// fails, naming `box_size`, when a side is shorter than twice the cut-off.
    fn cell_grid(r_max: f64, skin: f64, domain: &LeesEdwards) -> Result<([usize; 3], [f64; 3])> {
        let r_cut = 2.0 * r_max + skin;
        let l = domain.length();
        if skin.is_nan() || skin <= 0.0 || l.iter().any(|&li| li < 2.0 * r_cut) {
            return Err(Error::InvalidParameter {
                name: "box_size",
                value: format!("{l:?} m"),
                allowed: "every side at least twice the neighbour cut-off (2 R_max + skin)",
            });
        }
        let mut ncell = [1usize; 3];
        let mut cell_w = [0.0; 3];
        for k in 0..3 {
            ncell[k] = ((l[k] / r_cut).floor() as usize).clamp(1, 1 << 10);
            cell_w[k] = l[k] / ncell[k] as f64;
        }
        Ok((ncell, cell_w))
    }

    /// Number of cells per side.
    pub fn cells(&self) -> [usize; 3] {
        self.ncell
    }

    /// Number of builds so far (the first one included).
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// The listed pairs `[i, j]`, `i < j`, grouped by `i`, each row sorted by `j`.
    pub fn pairs(&self) -> &[[u32; 2]] {
        self.list.pairs()
    }

    /// Birth step of each listed pair's current contact ([`NO_CONTACT`] if
    /// not touching); empty unless contact tracking was requested.
    pub fn births(&self) -> &[u64] {
        &self.birth
    }

    /// Steps since the last build.
    pub fn steps_since_rebuild(&self) -> u64 {
        self.steps_since
    }

    /// Record one more step whose largest non-affine displacement since the
    /// build is `max_disp` (m) and whose largest displacement in the step
    /// itself (peculiar speed times dt) is `max_step` (m); updates the
    /// running maximum `M` and the inner list's `M'` (module docs).
    pub fn record_step(&mut self, max_disp: f64, max_step: f64) {
        self.steps_since += 1;
        if max_disp > self.max_disp {
            self.max_disp = max_disp;
        }
        self.inner.path += max_step;
        self.inner.steps += 1;
    }

    /// The displacement bound `2M + gdot t (2 R_max + 4M)` (m) of the module
    /// docs for shear rate `gdot` (1/s) and time `t` (s) since the build.
    pub fn displacement_bound(&self, shear_rate: f64, t: f64) -> f64 {
        let m = self.max_disp;
        2.0 * m + shear_rate * t * (2.0 * self.r_max + 4.0 * m)
    }

    /// True when [`displacement_bound`](Self::displacement_bound) exceeds the skin.
    pub fn needs_rebuild(&self, shear_rate: f64, dt: f64) -> bool {
        self.displacement_bound(shear_rate, self.steps_since as f64 * dt) > self.skin
    }

    /// Use an inner list of skin `skin` (m) from the next build on, or none
    /// (module docs, "Inner list"); an inner skin at least the outer one
    /// means none. Only the work per step depends on it, never a result.
    pub fn set_inner_skin(&mut self, skin: Option<f64>) {
        self.inner_skin = skin;
    }

    /// Whether the kernels use an inner list now.
    pub fn inner_active(&self) -> bool {
        self.inner.active
    }

    /// With an inner list in use, the index in the outer list of each of
    /// its pairs.
    pub(crate) fn inner_map(&self) -> Option<&[u32]> {
        self.inner.active.then_some(&self.inner.of[..])
    }

    /// Inner filters so far (the ones at builds included).
    pub fn inner_filters(&self) -> u64 {
        self.inner.filters
    }

    /// Pairs of the cell build's (outer) list; [`pairs`](Self::pairs) are
    /// the ones in use.
    pub fn outer_pairs(&self) -> usize {
        if self.inner.active {
            self.inner.outer.pairs().len()
        } else {
            self.list.pairs().len()
        }
    }

    /// True when the inner list must be filtered again before the next
    /// force evaluation: `2M' + gdot t' (2 R_max + 4M') > s_in`.
    pub fn needs_inner_filter(&self, shear_rate: f64, dt: f64) -> bool {
        let (m, t) = (self.inner.path, self.inner.steps as f64 * dt);
        self.inner.active
            && 2.0 * m + shear_rate * t * (2.0 * self.r_max + 4.0 * m) > self.inner.skin
    }

    /// After a build ([`rebuild_packed`](Self::rebuild_packed), or a
    /// restored list): keep the cell build's list as the outer one and
    /// filter the inner list from it, when an inner skin below the skin is
    /// set. `xr` are the particles, `vel` their velocities and `shift` the
    /// image shift table of the kernels at this step.
    pub(crate) fn split_inner(
        &mut self,
        xr: &[[f64; 4]],
        vel: &[[f64; 3]],
        shift: &[[f64; 4]; IMAGE_TABLE],
        parallel: bool,
    ) {
        self.inner.active = false;
        let Some(s) = self.inner_skin.filter(|&s| s < self.skin) else {
            return;
        };
        // Steps per filter in the last build interval: as observed, or
        // estimated (the bounds grow about linearly in time) when it had no
        // inner list; none before the first build (then try it).
        let per_filter = match self.inner.last_epoch {
            Some((steps, 0)) => steps as f64 * s / self.skin,
            Some((steps, filters)) => steps as f64 / filters as f64,
            None => f64::INFINITY,
        };
        if per_filter < INNER_MIN_STEPS {
            return;
        }
        let inner = &mut self.inner;
        inner.skin = s;
        std::mem::swap(&mut self.list, &mut inner.outer);
        std::mem::swap(&mut self.row_start, &mut inner.outer_row_start);
        // The "inner list before" is the outer list itself: index k is
        // outer pair k, with its birth.
        self.row_start.clear();
        self.row_start.extend_from_slice(&inner.outer_row_start);
        inner.of.clear();
        inner.of.extend(0..inner.outer.pairs().len() as u32);
        inner.active = true;
        self.filter_inner(xr, vel, shift, parallel);
    }

    /// Filter the inner list again from the outer one (module docs), the
    /// births carried over; resets `M'`. `xr`, `vel` and `shift` as the
    /// kernels read them (the velocities are not used); with `parallel`
    /// the rows are filtered in chunks of [`BUILD_CHUNK`] on the rayon pool
    /// (the same list either way).
    pub(crate) fn filter_inner(
        &mut self,
        xr: &[[f64; 4]],
        vel: &[[f64; 3]],
        shift: &[[f64; 4]; IMAGE_TABLE],
        parallel: bool,
    ) {
        use rayon::prelude::*;
        let inner = &mut self.inner;
        debug_assert!(inner.active);
        std::mem::swap(&mut inner.of, &mut inner.old_of);
        std::mem::swap(&mut self.birth, &mut inner.old_birth);
        std::mem::swap(&mut self.row_start, &mut inner.old_row_start);
        let n = xr.len();
        let n_chunks = n.div_ceil(BUILD_CHUNK);
        if inner.chunks.len() < n_chunks {
            inner.chunks.resize_with(n_chunks, FilterOut::default);
        }
        let ctx = FilterCtx {
            input: inner.outer.input((), xr, vel, shift),
            outer_row_start: &inner.outer_row_start,
            old_row_start: &inner.old_row_start,
            old_of: &inner.old_of,
            old_birth: &inner.old_birth,
            skin: inner.skin,
            track: self.track,
            simd: crate::simd::avx2_available(),
        };
        let run = |(c, out): (usize, &mut FilterOut)| {
            ctx.rows(c * BUILD_CHUNK..((c + 1) * BUILD_CHUNK).min(n), out);
        };
        let chunks = &mut inner.chunks[..n_chunks];
        if parallel {
            chunks.par_iter_mut().enumerate().for_each(run);
        } else {
            chunks.iter_mut().enumerate().for_each(run);
        }
        // Concatenate the chunks, each at its offset (copies; in parallel
        // with `parallel`).
        let outs = &inner.chunks[..n_chunks];
        let (pairs, codes) = (inner.outer.pairs(), inner.outer.codes());
        let total = outs.iter().map(|o| o.of.len()).sum();
        let list = self.list.edit_on(parallel);
        list.pair.resize(total, [0, 0]);
        list.code.resize(total, 0);
        inner.of.resize(total, 0);
        self.birth
            .resize(outs.iter().map(|o| o.birth.len()).sum(), 0);
        self.row_start.resize(n + 1, 0);
        self.row_start[0] = 0;
        let mut parts = Vec::with_capacity(n_chunks);
        {
            let (mut pair, mut code, mut of) =
                (&mut list.pair[..], &mut list.code[..], &mut inner.of[..]);
            let (mut birth, mut starts) = (&mut self.birth[..], &mut self.row_start[1..]);
            let mut first = 0u32;
            for out in outs {
                let k = out.of.len();
                parts.push(FilterCopy {
                    out,
                    first,
                    pair: take_front(&mut pair, k),
                    code: take_front(&mut code, k),
                    of: take_front(&mut of, k),
                    birth: take_front(&mut birth, out.birth.len()),
                    starts: take_front(&mut starts, out.counts.len()),
                });
                first += k as u32;
            }
        }
        let copy = |c: FilterCopy<'_>| {
            for ((p, q), &o) in c.pair.iter_mut().zip(c.code.iter_mut()).zip(&c.out.of) {
                (*p, *q) = (pairs[o as usize], codes[o as usize]);
            }
            c.of.copy_from_slice(&c.out.of);
            c.birth.copy_from_slice(&c.out.birth);
            let mut at = c.first;
            for (s, &k) in c.starts.iter_mut().zip(&c.out.counts) {
                at += k;
                *s = at;
            }
        };
        if parallel {
            parts.into_par_iter().for_each(copy);
        } else {
            parts.into_iter().for_each(copy);
        }
        drop(list);
        inner.path = 0.0;
        inner.steps = 0;
        inner.filters += 1;
        inner.epoch_filters += 1;
    }

    /// The deduplicated `(cell, image code)` entries that may hold
    /// neighbours of cell `c` (module docs): the image code of an entry is
    /// the box shift that brings that cell next to `c`.
    fn stencil(
        &self,
        c: [usize; 3],
        shift: i64,
        out: &mut [u32; 36],
        codes: &mut [u8; 36],
    ) -> usize {
        let [nx, ny, nz] = [
            self.ncell[0] as i64,
            self.ncell[1] as i64,
            self.ncell[2] as i64,
        ];
        let (cx, cy, cz) = (c[0] as i64, c[1] as i64, c[2] as i64);
        let mut keys = [0u64; 36];
        let mut n = 0;
        for dy in -1..=1 {
            let ly = cy + dy;
            let (layer, first, last, k) = if ly < 0 {
                (ny - 1, cx + shift - 1, cx + shift + 2, -1)
            } else if ly >= ny {
                (0, cx - shift - 2, cx - shift + 1, 1)
            } else {
                (ly, cx - 1, cx + 1, 0)
            };
            for col in first..=last {
                let mx = col.rem_euclid(nx) as usize;
                let m = col.div_euclid(nx);
                for dz in -1..=1 {
                    let z = cz + dz;
                    let mz = z.rem_euclid(nz) as usize;
                    let code = ImageCode {
                        k: k as i8,
                        m: m as i8,
                        n: z.div_euclid(nz) as i8,
                    }
                    .pack();
                    let f = flat_cell(self.ncell, [mx, layer as usize, mz]);
                    keys[n] = ((f as u64) << 8) | code as u64;
                    n += 1;
                }
            }
        }
        let s = &mut keys[..n];
        s.sort_unstable();
        let mut m = 0;
        for k in 0..n {
            if k == 0 || keys[k] != keys[m - 1] {
                keys[m] = keys[k];
                m += 1;
            }
        }
        for k in 0..m {
            out[k] = (keys[k] >> 8) as u32;
            codes[k] = (keys[k] & 0xff) as u8;
        }
        m
    }

    /// Counting-sort `xr` (inside the box) by cell and return the particle
    /// indices in cell order (stable: by index within a cell). The engine
    /// renumbers its particles in this order at every build (spatial
    /// sorting), after which [`rebuild_packed`](Self::rebuild_packed) finds
    /// the identity order and skips half of the candidates for free.
    /// With `parallel` the cells of the particles are found on the rayon
    /// pool (the same order).
    pub(crate) fn cell_order(&mut self, xr: &[[f64; 4]], parallel: bool) -> &[u32] {
        use rayon::prelude::*;
        let (w, nc) = (self.cell_w, self.ncell);
        let cell = |(c, p): (&mut u32, &[f64; 4])| {
            *c = flat_cell(nc, cell_index(w, nc, p)) as u32;
        };
        self.cell_of.resize(xr.len(), 0);
        if parallel {
            self.cell_of.par_iter_mut().zip(xr).for_each(cell);
        } else {
            self.cell_of.iter_mut().zip(xr).for_each(cell);
        }
        self.cell_start.iter_mut().for_each(|c| *c = 0);
        for &f in &self.cell_of {
            self.cell_start[f as usize + 1] += 1;
        }
        for k in 1..self.cell_start.len() {
            self.cell_start[k] += self.cell_start[k - 1];
        }
        let mut fill: Vec<u32> = std::mem::take(&mut self.row_buf);
        fill.clear();
        fill.extend_from_slice(&self.cell_start[..self.cell_start.len() - 1]);
        self.cell_sorted.resize(xr.len(), 0);
        for i in 0..xr.len() {
            let f = self.cell_of[i] as usize;
            self.cell_sorted[fill[f] as usize] = i as u32;
            fill[f] += 1;
        }
        self.row_buf = fill;
        &self.cell_sorted
    }

    /// The engine renumbered its particles in the order of the last
    /// [`cell_order`](Self::cell_order) (spatial sorting): the cells of the
    /// particles are known without a new sort, as `cell_of` permuted and
    /// `cell_sorted` the identity.
    pub(crate) fn cells_follow_renumbering(&mut self, parallel: bool) {
        use rayon::prelude::*;
        let old = std::mem::take(&mut self.cell_of);
        gather_into(&mut self.cell_of, &old, &self.cell_sorted, parallel);
        let identity = |(k, c): (usize, &mut u32)| *c = k as u32;
        if parallel {
            self.cell_sorted
                .par_iter_mut()
                .enumerate()
                .for_each(identity);
        } else {
            self.cell_sorted.iter_mut().enumerate().for_each(identity);
        }
        self.cells_current = true;
    }

    /// Renumber the particles of the current list (`order[k]` is the old
    /// index of new particle `k`) so that the next build carries the contact
    /// birth steps over to the same physical pairs. Only touching pairs are
    /// kept (the list is rebuilt right after); without contact tracking
    /// there is nothing to carry.
    pub(crate) fn renumber(&mut self, order: &[u32]) {
        if !self.track || self.row_start.len() != order.len() + 1 {
            return;
        }
        let mut new_of_old = vec![0u32; order.len()];
        for (k, &o) in order.iter().enumerate() {
            new_of_old[o as usize] = k as u32;
        }
        let mut kept: Vec<([u32; 2], u64)> = self
            .list
            .pairs()
            .iter()
            .zip(&self.birth)
            .filter(|(_, &b)| b != NO_CONTACT)
            .map(|(p, &b)| {
                let (a, c) = (new_of_old[p[0] as usize], new_of_old[p[1] as usize]);
                ([a.min(c), a.max(c)], b)
            })
            .collect();
        kept.sort_unstable_by_key(|e| e.0);
        let list = self.list.edit();
        list.pair.clear();
        // Codes are not kept (the list is rebuilt before the next use).
        list.code.clear();
        list.code.resize(kept.len(), 0);
        self.birth.clear();
        self.row_start.iter_mut().for_each(|r| *r = 0);
        for (p, b) in &kept {
            list.pair.push(*p);
            self.birth.push(*b);
            self.row_start[p[0] as usize + 1] += 1;
        }
        for k in 1..self.row_start.len() {
            self.row_start[k] += self.row_start[k - 1];
        }
    }

    /// Append the dynamic state (the pair list, its image codes and contact
    /// births, the build offset, the displacement tracking and the build
    /// count) to a checkpoint payload; everything else is scratch rebuilt at
    /// the next build or geometry fixed by [`new`](Self::new).
    /// With an inner list the outer list is saved, with the births of its
    /// pairs (the inner list is filtered again after loading, module docs).
    pub(crate) fn save_state(&self, w: &mut crate::checkpoint::Writer) {
        let inner = &self.inner;
        if inner.active {
            let mut birth = vec![
                NO_CONTACT;
                if self.track {
                    inner.outer.pairs().len()
                } else {
                    0
                }
            ];
            for (&o, &b) in inner.of.iter().zip(&self.birth) {
                birth[o as usize] = b;
            }
            w.u32s(inner.outer.pairs());
            w.u32_vec(&inner.outer_row_start);
            w.bytes(inner.outer.codes());
            w.u64_vec(&birth);
        } else {
            w.u32s(self.list.pairs());
            w.u32_vec(&self.row_start);
            w.bytes(self.list.codes());
            w.u64_vec(&self.birth);
        }
        w.f64(self.build_offset);
        w.f64s(&self.disp);
        w.f64(self.max_disp);
        w.u64(self.steps_since);
        w.u64(self.rebuilds);
    }

    /// Read back what [`save_state`](Self::save_state) wrote into a list made
    /// by [`new`](Self::new) for the same `n` particles, checking every
    /// length and index, and that no contact began after `step` (the
    /// checkpoint's current step: a duration is `step - birth`).
    pub(crate) fn load_state(
        &mut self,
        r: &mut crate::checkpoint::Reader<'_>,
        step: u64,
    ) -> Result<()> {
        use crate::checkpoint::ensure;
        let n = self.disp.len();
        let pair = r.u32s::<2>()?;
        let row_start = r.u32_vec()?;
        let code = r.bytes()?;
        let birth = r.u64_vec()?;
        let np = pair.len();
        ensure(
            row_start.len() == n + 1,
            "the pair list has the wrong number of rows",
        )?;
        ensure(
            row_start[0] == 0
                && row_start.windows(2).all(|w| w[0] <= w[1])
                && row_start[n] as usize == np,
            "the rows of the pair list are out of order",
        )?;
        ensure(
            pair.iter().enumerate().all(|(k, p)| {
                let i = p[0] as usize;
                i < n
                    && (p[1] as usize) < n
                    && row_start[i] as usize <= k
                    && k < row_start[i + 1] as usize
            }),
            "a pair names a particle outside the box or the wrong row",
        )?;
        ensure(
            code.len() == np && code.iter().all(|&c| (c as usize) < IMAGE_CODES),
            "the image codes do not match the pairs",
        )?;
        ensure(
            birth.len() == if self.track { np } else { 0 },
            "the contact births do not match the pairs",
        )?;
        ensure(
            birth.iter().all(|&b| b == NO_CONTACT || b <= step),
            "a contact begins after the current step",
        )?;
        let list = self.list.edit();
        (*list.pair, *list.code) = (pair, code);
        drop(list);
        self.row_start = row_start;
        self.birth = birth;
        // The cell build's list: `split_inner` follows.
        self.inner.active = false;
        self.build_offset = r.f64()?;
        let disp = r.f64s::<3>()?;
        ensure(
            disp.len() == n,
            "the displacement tracking has the wrong length",
        )?;
        self.disp = disp;
        self.max_disp = r.f64()?;
        self.steps_since = r.u64()?;
        self.rebuilds = r.u64()?;
        Ok(())
    }

    /// Rebuild cells and pairs for positions `pos` (inside the box) and radii
    /// `radius` at step `step`, carrying contact birth steps over; resets the
    /// displacement tracking. Allocates only when the list grows.
    pub fn rebuild(
        &mut self,
        domain: &LeesEdwards,
        pos: &[[f64; 3]],
        radius: &[f64],
        step: u64,
    ) -> Ended {
        let mut xr = std::mem::take(&mut self.scratch_xr);
        xr.clear();
        xr.extend(pos.iter().zip(radius).map(|(p, r)| [p[0], p[1], p[2], *r]));
        let e = self.rebuild_packed(domain, &xr, step, false);
        self.scratch_xr = xr;
        e
    }

    /// [`rebuild`](Self::rebuild) from positions and radii packed as
    /// `[x, y, z, R]` (inside the box); with `parallel` the rows are built
    /// in fixed chunks of [`BUILD_CHUNK`] particles on the rayon pool (the
    /// list is the same for any number of threads).
    pub fn rebuild_packed(
        &mut self,
        domain: &LeesEdwards,
        xr: &[[f64; 4]],
        step: u64,
        parallel: bool,
    ) -> Ended {
        use rayon::prelude::*;
        let n = xr.len();
        // Linked cells by counting sort (unless known from the renumbering).
        if !std::mem::take(&mut self.cells_current) {
            self.cell_order(xr, parallel);
        }
        gather_into(&mut self.sorted_xr, xr, &self.cell_sorted, parallel);
        // Padding read (and masked) by the four-wide candidate scan.
        self.sorted_xr.extend([[f64::NAN; 4]; 3]);

        // Keep the old list for the birth carry-over.
        let list = self.list.edit();
        std::mem::swap(list.pair, &mut self.old_pair);
        std::mem::swap(&mut self.birth, &mut self.old_birth);
        std::mem::swap(&mut self.row_start, &mut self.old_row_start);
        list.pair.clear();
        list.code.clear();
        drop(list);
        self.row_start.clear();
        self.row_start.push(0);

        let shift =
            ((domain.offset() / self.cell_w[0]).floor() as i64).clamp(0, self.ncell[0] as i64 - 1);
        if shift != self.stencil_shift {
            // Every cell's stencil for the new shift (in parallel with
            // `parallel`: each cell's entry depends only on the cell).
            let (mut cells, mut codes, mut lens) = (
                std::mem::take(&mut self.stencil_cells),
                std::mem::take(&mut self.stencil_codes),
                std::mem::take(&mut self.stencil_len),
            );
            let ncell = self.ncell;
            let fill = |f: usize, st: &mut [u32; 36], sc: &mut [u8; 36], len: &mut u8| {
                let c = cell_of_flat(ncell, f);
                *len = self.stencil(c, shift, st, sc) as u8;
            };
            if parallel {
                cells
                    .par_iter_mut()
                    .zip(codes.par_iter_mut())
                    .zip(lens.par_iter_mut())
                    .enumerate()
                    .for_each(|(f, ((st, sc), len))| fill(f, st, sc, len));
            } else {
                for (f, ((st, sc), len)) in cells
                    .iter_mut()
                    .zip(codes.iter_mut())
                    .zip(lens.iter_mut())
                    .enumerate()
                {
                    fill(f, st, sc, len);
                }
            }
            (self.stencil_cells, self.stencil_codes, self.stencil_len) = (cells, codes, lens);
            self.stencil_shift = shift;
        }
        self.build_offset = domain.offset();
        let sorted = is_identity(&self.cell_sorted, parallel);
        let l = domain.length();
        let off = domain.offset();
        let mut shifts = [[0.0f64; 3]; IMAGE_CODES];
        for (c, s) in shifts.iter_mut().enumerate() {
            let ic = ImageCode::unpack(c as u8);
            let (k, m, n) = (ic.k as f64, ic.m as f64, ic.n as f64);
            *s = [k * off + m * l[0], k * l[1], n * l[2]];
        }

        // Rows, in fixed chunks of particles.
        let n_chunks = n.div_ceil(BUILD_CHUNK);
        if self.chunk_rows.len() < n_chunks {
            self.chunk_rows.resize_with(n_chunks, Vec::new);
            self.chunk_counts.resize_with(n_chunks, Vec::new);
        }
        {
            let ctx = RowCtx {
                xr,
                sorted,
                shifts: &shifts,
                skin: self.skin,
                cell_of: &self.cell_of,
                cell_start: &self.cell_start,
                cell_sorted: &self.cell_sorted,
                sorted_xr: &self.sorted_xr,
                stencil_cells: &self.stencil_cells,
                stencil_codes: &self.stencil_codes,
                stencil_len: &self.stencil_len,
                simd: crate::simd::avx2_available(),
            };
            let rows = &mut self.chunk_rows[..n_chunks];
            let counts = &mut self.chunk_counts[..n_chunks];
            if parallel {
                rows.par_iter_mut()
                    .zip(counts.par_iter_mut())
                    .enumerate()
                    .for_each(|(c, (r, k))| ctx.rows(c * BUILD_CHUNK, n, r, k));
            } else {
                for (c, (r, k)) in rows.iter_mut().zip(counts.iter_mut()).enumerate() {
                    ctx.rows(c * BUILD_CHUNK, n, r, k);
                }
            }
        }
        // Concatenate the chunks' rows into the list (each chunk's pairs at
        // its offset; in parallel with `parallel`).
        let mut offset = Vec::with_capacity(n_chunks + 1);
        offset.push(0usize);
        for r in &self.chunk_rows[..n_chunks] {
            offset.push(offset.last().unwrap() + r.len());
        }
        let total = offset[n_chunks];
        let list = self.list.edit_on(parallel);
        list.pair.resize(total, [0, 0]);
        list.code.resize(total, 0);
        self.row_start.resize(n + 1, 0);
        let (chunk_rows, chunk_counts) = (&self.chunk_rows, &self.chunk_counts);
        let copy = |c: usize, pair: &mut [[u32; 2]], code: &mut [u8], starts: &mut [u32]| {
            let first = c * BUILD_CHUNK;
            let mut at = 0usize;
            for (k, (&cnt, start)) in chunk_counts[c].iter().zip(starts.iter_mut()).enumerate() {
                let i = (first + k) as u32;
                let keys = &chunk_rows[c][at..at + cnt as usize];
                for ((p, o), &key) in pair[at..].iter_mut().zip(&mut code[at..]).zip(keys) {
                    *p = [i, (key >> 8) as u32];
                    *o = (key & 0xff) as u8;
                }
                at += cnt as usize;
                *start = (offset[c] + at) as u32;
            }
        };
        // Split the list at the chunk offsets (row_start[1..] by chunk).
        let mut parts = Vec::with_capacity(n_chunks);
        {
            let (mut pr, mut cr, mut sr) = (
                &mut list.pair[..],
                &mut list.code[..],
                &mut self.row_start[1..],
            );
            for c in 0..n_chunks {
                let len = offset[c + 1] - offset[c];
                let rows = BUILD_CHUNK.min(n - c * BUILD_CHUNK);
                let (p, q) = (take_front(&mut pr, len), take_front(&mut cr, len));
                parts.push((c, p, q, take_front(&mut sr, rows)));
            }
        }
        if parallel {
            parts
                .into_par_iter()
                .for_each(|(c, p, q, r)| copy(c, p, q, r));
        } else {
            parts.into_iter().for_each(|(c, p, q, r)| copy(c, p, q, r));
        }

        drop(list);
        let pairs = self.list.pairs();
        let mut ended = Ended::default();
        if self.track {
            self.birth.clear();
            self.birth.resize(pairs.len(), NO_CONTACT);
            let first_build = self.old_row_start.len() != n + 1;
            if !first_build {
                for i in 0..n {
                    let (a, b) = (self.row_start[i] as usize, self.row_start[i + 1] as usize);
                    let (oa, ob) = (
                        self.old_row_start[i] as usize,
                        self.old_row_start[i + 1] as usize,
                    );
                    let mut p = a;
                    for o in oa..ob {
                        let born = self.old_birth[o];
                        if born == NO_CONTACT {
                            continue;
                        }
                        let j = self.old_pair[o][1];
                        while p < b && pairs[p][1] < j {
                            p += 1;
                        }
                        if p < b && pairs[p][1] == j {
                            self.birth[p] = born;
                        } else {
                            ended.count += 1;
                            ended.steps += step.saturating_sub(born);
                        }
                    }
                }
            }
        }
        if parallel {
            self.disp.par_iter_mut().for_each(|d| *d = [0.0; 3]);
        } else {
            self.disp.iter_mut().for_each(|d| *d = [0.0; 3]);
        }
        self.max_disp = 0.0;
        if self.rebuilds > 0 {
            self.inner.last_epoch = Some((self.steps_since, self.inner.epoch_filters));
        }
        self.inner.epoch_filters = 0;
        self.steps_since = 0;
        self.rebuilds += 1;
        // The cell build's list is in use until `split_inner`.
        self.inner.active = false;
        ended
    }
}

/// Particles per chunk of the (parallel) row build.
pub const BUILD_CHUNK: usize = 256;

/// Number of image codes: `k` (y image) in -1..=1, `m` (x box shifts) in
/// -2..=2, `n` (z box shifts) in -1..=1.
pub const IMAGE_CODES: usize = 45;

/// Image code of a listed pair: the image of j nearest to i at the build is
/// `r_j' = r_j + S`, `S = (k delta + m Lx, k Ly, n Lz)`, and it moves at
/// `v_j + k gdot Ly x̂`. Between builds the engine keeps positions
/// unwrapped (no periodization), so the same image stays the nearest for
/// every pair that can touch, with `delta` advancing continuously.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageCode {
    /// y image index.
    pub k: i8,
    /// Multiples of Lx added in x.
    pub m: i8,
    /// Multiples of Lz added in z.
    pub n: i8,
}

impl ImageCode {
    /// Pack into a byte (`< IMAGE_CODES`).
    pub fn pack(self) -> u8 {
        ((self.k + 1) * 15 + (self.m + 2) * 3 + (self.n + 1)) as u8
    }

    /// Unpack a byte made by [`pack`](Self::pack).
    pub fn unpack(c: u8) -> Self {
        let c = c as i8;
        ImageCode {
            k: c / 15 - 1,
            m: (c % 15) / 3 - 2,
            n: c % 3 - 1,
        }
    }
}

struct RowCtx<'a> {
    xr: &'a [[f64; 4]],
    /// The particles are in cell order (`cell_sorted` is the identity).
    sorted: bool,
    /// Image shift `S` of each image code at the build.
    shifts: &'a [[f64; 3]; IMAGE_CODES],
    skin: f64,
    cell_of: &'a [u32],
    cell_start: &'a [u32],
    cell_sorted: &'a [u32],
    sorted_xr: &'a [[f64; 4]],
    stencil_cells: &'a [[u32; 36]],
    stencil_codes: &'a [[u8; 36]],
    stencil_len: &'a [u8],
    /// Use the AVX2 candidate scan ([`crate::simd::scan_candidates`]).
    simd: bool,
}

impl RowCtx<'_> {
    /// Rows of particles `first..first + BUILD_CHUNK` (capped at `n`):
    /// sorted keys `(j << 8) | code` into `out`, row lengths into `counts`.
    ///
    /// Each stencil entry carries the image shift `S` of its cell, so the
    /// separation is `r_i - r_j - S` without a minimum-image search: the
    /// image within the cut-off is unique (sides >= 2 r_cut), so it is the
    /// one [`LeesEdwards::separation`] would pick.
    fn rows(&self, first: usize, n: usize, out: &mut Vec<u64>, counts: &mut Vec<u32>) {
        out.clear();
        counts.clear();
        // The candidate runs of one particle (sorted path), reused.
        let mut runs = [crate::simd::CandidateRun::default(); 36];
        for i in first..(first + BUILD_CHUNK).min(n) {
            let ci = self.cell_of[i] as usize;
            let len = self.stencil_len[ci] as usize;
            let cells = &self.stencil_cells[ci][..len];
            let codes = &self.stencil_codes[ci][..len];
            let start = out.len();
            let a = self.xr[i];
            let ra = a[3] + self.skin;
            if self.sorted {
                // Cell order: particle k of the cell list is k itself, and
                // cells of lower index hold only j < i. Consecutive stencil
                // cells with the same image code (neighbours in z) are one
                // contiguous run of candidates.
                let mut n_runs = 0;
                for (&c, &code) in cells.iter().zip(codes) {
                    let c = c as usize;
                    if c < ci {
                        continue;
                    }
                    let s = if c == ci {
                        i + 1
                    } else {
                        self.cell_start[c] as usize
                    };
                    let e = (self.cell_start[c + 1] as usize).max(s);
                    if n_runs > 0 && runs[n_runs - 1].end == s && runs[n_runs - 1].code == code {
                        runs[n_runs - 1].end = e;
                    } else {
                        let sh = &self.shifts[code as usize % IMAGE_CODES];
                        let o = [a[0] - sh[0], a[1] - sh[1], a[2] - sh[2]];
                        runs[n_runs] = crate::simd::CandidateRun {
                            start: s,
                            end: e,
                            o,
                            code,
                        };
                        n_runs += 1;
                    }
                }
                crate::simd::scan_candidates(self.simd, self.sorted_xr, &runs[..n_runs], ra, out);
            } else {
                for (&c, &code) in cells.iter().zip(codes) {
                    let (s, e) = (
                        self.cell_start[c as usize] as usize,
                        self.cell_start[c as usize + 1] as usize,
                    );
                    let sh = &self.shifts[code as usize % IMAGE_CODES];
                    let o = [a[0] - sh[0], a[1] - sh[1], a[2] - sh[2]];
                    for (&j, b) in self.cell_sorted[s..e].iter().zip(&self.sorted_xr[s..e]) {
                        if (j as usize) > i && crate::simd::within_cutoff(o, ra, b) {
                            out.push(((j as u64) << 8) | code as u64);
                        }
                    }
                }
            }
            out[start..].sort_unstable();
            counts.push((out.len() - start) as u32);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force: all pairs within reach by the minimum image.
    fn brute(domain: &LeesEdwards, pos: &[[f64; 3]], rad: &[f64], skin: f64) -> Vec<[u32; 2]> {
        let mut v = Vec::new();
        for i in 0..pos.len() {
            for j in i + 1..pos.len() {
                let (d, _) = domain.separation(&pos[i], &pos[j]);
                let reach = rad[i] + rad[j] + skin;
                if d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach {
                    v.push([i as u32, j as u32]);
                }
            }
        }
        v
    }

    #[test]
    fn the_flat_cell_index_and_its_inverse_agree() {
        for ncell in [[3, 3, 3], [4, 7, 5], [31, 31, 31], [2, 9, 1]] {
            let total = ncell[0] * ncell[1] * ncell[2];
            let mut seen = vec![false; total];
            for x in 0..ncell[0] {
                for y in 0..ncell[1] {
                    for z in 0..ncell[2] {
                        let f = flat_cell(ncell, [x, y, z]);
                        assert!(
                            f < total && !seen[f],
                            "{ncell:?}: {f} twice or out of range"
                        );
                        seen[f] = true;
                        assert_eq!(cell_of_flat(ncell, f), [x, y, z], "{ncell:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn cells_find_every_pair_for_any_offset_and_box() {
        let mut state = 12345u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for &(lx, ly, lz) in &[
            (5.0, 5.0, 5.0),
            (2.5, 2.6, 2.45),
            (7.1, 3.3, 4.0),
            (3.0, 9.0, 2.5),
        ] {
            let mut le = LeesEdwards::new([lx, ly, lz], 1.0).unwrap();
            let n = 200;
            let pos: Vec<[f64; 3]> = (0..n)
                .map(|_| [rnd() * lx, rnd() * ly, rnd() * lz])
                .collect();
            let rad: Vec<f64> = (0..n).map(|_| 0.45 + 0.1 * rnd()).collect();
            let mut nl = NeighborList::new(n, 0.55, 0.1, &le, false).unwrap();
            for t in [0.0, 0.37, 1.0, 1.9, 2.77, 4.2] {
                le.set_time(t);
                nl.rebuild(&le, &pos, &rad, 0);
                assert_eq!(
                    nl.pairs(),
                    &brute(&le, &pos, &rad, 0.1)[..],
                    "{lx} {ly} {lz} t {t}"
                );
                // The same in cell order (the engine's spatial sorting),
                // where whole cells of lower index are skipped.
                let xr: Vec<[f64; 4]> = pos
                    .iter()
                    .zip(&rad)
                    .map(|(p, r)| [p[0], p[1], p[2], *r])
                    .collect();
                let order = nl.cell_order(&xr, false).to_vec();
                let sp: Vec<[f64; 3]> = order.iter().map(|&i| pos[i as usize]).collect();
                let sr: Vec<f64> = order.iter().map(|&i| rad[i as usize]).collect();
                nl.rebuild(&le, &sp, &sr, 0);
                assert!(nl
                    .cell_sorted
                    .iter()
                    .enumerate()
                    .all(|(k, &i)| k == i as usize));
                assert_eq!(nl.pairs(), &brute(&le, &sp, &sr, 0.1)[..], "sorted, t {t}");
            }
        }
    }

    /// The kernels' shift table at the build (`[S_x, S_y, S_z, 0]`).
    fn shift_table(le: &LeesEdwards) -> [[f64; 4]; IMAGE_TABLE] {
        let (l, off) = (le.length(), le.offset());
        let mut t = [[0.0; 4]; IMAGE_TABLE];
        for (c, s) in t.iter_mut().enumerate().take(IMAGE_CODES) {
            let ic = ImageCode::unpack(c as u8);
            let (k, m, n) = (ic.k as f64, ic.m as f64, ic.n as f64);
            *s = [k * off + m * l[0], k * l[1], n * l[2], 0.0];
        }
        t
    }

    #[test]
    fn the_inner_filter_keeps_the_pairs_within_its_skin_and_every_contact() {
        let mut state = 777u64;
        let mut rnd = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (side, n) = (6.0, 300);
        let mut le = LeesEdwards::new([side; 3], 1.0).unwrap();
        le.set_time(1.3);
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|_| [rnd() * side, rnd() * side, rnd() * side])
            .collect();
        let rad: Vec<f64> = (0..n).map(|_| 0.45 + 0.1 * rnd()).collect();
        let mut xr: Vec<[f64; 4]> = pos
            .iter()
            .zip(&rad)
            .map(|(p, r)| [p[0], p[1], p[2], *r])
            .collect();
        let vel = vec![[0.0; 3]; n];
        let shift = shift_table(&le);
        let outer = brute(&le, &pos, &rad, 0.3);
        let mut filtered = Vec::new();
        for parallel in [false, true] {
            let mut nl = NeighborList::new(n, 0.55, 0.3, &le, true).unwrap();
            nl.rebuild(&le, &pos, &rad, 0);
            nl.set_inner_skin(Some(0.05));
            nl.split_inner(&xr, &vel, &shift, parallel);
            assert!(nl.inner_active());
            assert_eq!(nl.outer_pairs(), outer.len());
            assert_eq!(nl.pairs(), &brute(&le, &pos, &rad, 0.05)[..]);
            assert!(nl.pairs().len() < outer.len());
            // Two pairs of the inner list, one flagged as touching; both
            // then beyond the inner reach (their grains shrunk): only the
            // flagged one stays, with its birth.
            let (a, b) = (nl.pairs()[0], *nl.pairs().last().unwrap());
            nl.birth[0] = 7;
            for k in [a[0], a[1], b[0], b[1]] {
                xr[k as usize][3] = 0.01;
            }
            nl.filter_inner(&xr, &vel, &shift, parallel);
            for k in [a[0], a[1], b[0], b[1]] {
                xr[k as usize][3] = rad[k as usize];
            }
            assert_eq!(nl.pairs()[0], a);
            assert_eq!(nl.births()[0], 7);
            assert!(!nl.pairs().contains(&b));
            assert!(nl.births()[1..].iter().all(|&t| t == NO_CONTACT));
            // The rows index the filtered pairs, and their outer indices
            // name the same pairs.
            let rows = &nl.row_start;
            assert!(
                (0..n).all(|i| nl.pairs()[rows[i] as usize..rows[i + 1] as usize]
                    .iter()
                    .all(|p| p[0] as usize == i))
            );
            let of = nl.inner_map().unwrap();
            assert!(of
                .iter()
                .zip(nl.pairs())
                .all(|(&o, p)| outer[o as usize] == *p));
            filtered.push(nl.pairs().to_vec());
        }
        assert_eq!(
            filtered[0], filtered[1],
            "serial and parallel filters differ"
        );
    }
}
