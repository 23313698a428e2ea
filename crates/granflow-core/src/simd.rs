//! The hot loops of a step, each as a portable scalar loop and, on x86-64
//! CPUs with AVX2 (detected at run time), four numbers per instruction:
//! * [`reach_hits`], pass 1 of the pair kernel ([`crate::engine`]): which
//!   listed pairs are within reach, `|r_ij|^2 < (R_i + R_j)^2` with
//!   `r_ij = x_i - x_j - S(code)`;
//! * [`pair_forces`], pass 2 of the pair kernel: the geometry, overlap
//!   rate and law of the pairs within reach, handed pair by pair (in order)
//!   to the engine's scatter;
//! * [`scan_candidates`], the neighbour-list build ([`crate::neighbor`]):
//!   which particles of a run of cells are within `R_i + R_j + skin`;
//! * [`gather_kick_drift`], the particle pass of a step on any number of
//!   threads (one particle's three components per instruction).
//!
//! Both implementations give the same bits: each lane does the scalar
//! operations in the scalar order (`d = (a - b) - s`,
//! `r2 = (d0 d0 + d1 d1) + d2 d2`, `reach = a3 + b3`), and IEEE arithmetic
//! is exact per lane (no fused multiply-add).
//!
//! The only `unsafe` code of the crate: the AVX2 functions (called only
//! after run-time detection), their 32-byte loads from whole `[f64; 4]`
//! references, and [`prefetch`] (a cache hint, which reads nothing).
#![allow(unsafe_code)]

use crate::contact::NormalLaw;
use crate::engine::{IMAGE_TABLE, PAIR_BLOCK};

/// The indices `q` (into `pair`) of the pairs of `range` within reach, in
/// order, written to the front of `hits`; returns how many. `range` holds at
/// most `hits.len()` pairs (checked).
#[inline]
pub(crate) fn reach_hits<L>(
    simd: bool,
    input: &PairInput<'_, L>,
    range: std::ops::Range<usize>,
    hits: &mut [u32; PAIR_BLOCK],
) -> usize {
    reach_hits_with::<L, false>(simd, input, range, 0.0, hits)
}

/// [`reach_hits`] with the reach widened by `pad` (m): the pairs with
/// `|r_ij| < R_i + R_j + pad` (the inner list's filter,
/// [`crate::neighbor`]).
#[inline]
pub(crate) fn reach_hits_padded<L>(
    simd: bool,
    input: &PairInput<'_, L>,
    range: std::ops::Range<usize>,
    pad: f64,
    hits: &mut [u32; PAIR_BLOCK],
) -> usize {
    reach_hits_with::<L, true>(simd, input, range, pad, hits)
}

/// The checked dispatch of both: AVX2 or scalar, with `PAD` the reach
/// widened by `pad`.
#[inline(always)]
fn reach_hits_with<L, const PAD: bool>(
    simd: bool,
    input: &PairInput<'_, L>,
    range: std::ops::Range<usize>,
    pad: f64,
    hits: &mut [u32; PAIR_BLOCK],
) -> usize {
    assert!(range.start <= range.end && range.end <= input.pair.len() && range.len() <= PAIR_BLOCK);
    #[cfg(target_arch = "x86_64")]
    if simd {
        // SAFETY: `simd` is only set when the CPU has AVX2 (`avx2_available`);
        // the range is inside `pair` and no longer than `hits` (above).
        return unsafe { reach_hits_avx2::<L, PAD>(input, range, pad, hits) };
    }
    let _ = simd;
    reach_hits_scalar::<L, PAD>(input, range, pad, 0, hits)
}

/// Whether the AVX2 paths may be used on this CPU (AVX2 and POPCNT, which
/// the pair kernel's compaction counts with; every AVX2 CPU has it).
pub(crate) fn avx2_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("popcnt")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// Scalar pass 1 over `range`, appending to `hits` from `n_hits`
/// (branch-free compaction); returns the new count. With `PAD` the reach
/// is `R_i + R_j + pad`.
#[inline(always)]
fn reach_hits_scalar<L, const PAD: bool>(
    input: &PairInput<'_, L>,
    range: std::ops::Range<usize>,
    pad: f64,
    mut n_hits: usize,
    hits: &mut [u32; PAIR_BLOCK],
) -> usize {
    let (xr, shift) = (input.xr, input.shift);
    for q in range {
        let [i, j] = input.pair[q];
        let a = &xr[i as usize];
        let b = &xr[j as usize];
        let s = &shift[input.code[q] as usize & (IMAGE_TABLE - 1)];
        let d = [a[0] - b[0] - s[0], a[1] - b[1] - s[1], a[2] - b[2] - s[2]];
        let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let reach = if PAD { a[3] + b[3] + pad } else { a[3] + b[3] };
        let hit = r2 < reach * reach;
        hits[n_hits & (PAIR_BLOCK - 1)] = q as u32;
        n_hits += hit as usize;
    }
    n_hits
}

/// One pair's `[d0, d1, d2, reach]`: `(a - b) - s` in lanes 0–2 and
/// `a + b` in lane 3, from 32-byte loads of `[x, y, z, R]` and the shift.
///
/// # Safety
/// `i` and `j` are below `xr.len()` (an entry of a [`PairInput`]'s pairs).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn pair_row(
    xr: &[[f64; 4]],
    shift: &[[f64; 4]; IMAGE_TABLE],
    [i, j]: [u32; 2],
    code: u8,
) -> std::arch::x86_64::__m256d {
    use std::arch::x86_64::*;
    // SAFETY: i, j < xr.len() (the caller); the code is masked into the table.
    let (a, b) = unsafe { (xr.get_unchecked(i as usize), xr.get_unchecked(j as usize)) };
    let s = &shift[code as usize & (IMAGE_TABLE - 1)];
    // SAFETY: each pointer is to a whole `[f64; 4]` (32 bytes).
    let (a, b, s) = unsafe {
        (
            _mm256_loadu_pd(a.as_ptr()),
            _mm256_loadu_pd(b.as_ptr()),
            _mm256_loadu_pd(s.as_ptr()),
        )
    };
    let t = _mm256_sub_pd(_mm256_sub_pd(a, b), s);
    let u = _mm256_add_pd(a, b);
    _mm256_blend_pd::<0b1000>(t, u)
}

/// Transpose four `[d0, d1, d2, reach]` rows into component vectors (lane
/// k = row k).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
fn transpose(
    v0: std::arch::x86_64::__m256d,
    v1: std::arch::x86_64::__m256d,
    v2: std::arch::x86_64::__m256d,
    v3: std::arch::x86_64::__m256d,
) -> [std::arch::x86_64::__m256d; 4] {
    use std::arch::x86_64::*;
    let lo01 = _mm256_unpacklo_pd(v0, v1); // d0_0 d0_1 d2_0 d2_1
    let hi01 = _mm256_unpackhi_pd(v0, v1); // d1_0 d1_1 r_0 r_1
    let lo23 = _mm256_unpacklo_pd(v2, v3);
    let hi23 = _mm256_unpackhi_pd(v2, v3);
    [
        _mm256_permute2f128_pd::<0x20>(lo01, lo23),
        _mm256_permute2f128_pd::<0x20>(hi01, hi23),
        _mm256_permute2f128_pd::<0x31>(lo01, lo23),
        _mm256_permute2f128_pd::<0x31>(hi01, hi23),
    ]
}

/// For each 4-bit mask of the pairs of a quad within reach, the lanes of
/// its set bits in order (then zeros): the compaction of [`reach_hits_avx2`]
/// is one 16-byte store of `q + COMPACT[mask]`.
const COMPACT: [[u32; 4]; 16] = {
    let mut t = [[0u32; 4]; 16];
    let mut m = 0;
    while m < 16 {
        let (mut k, mut n) = (0, 0);
        while k < 4 {
            if m >> k & 1 == 1 {
                t[m][n] = k as u32;
                n += 1;
            }
            k += 1;
        }
        m += 1;
    }
    t
};

/// AVX2 pass 1: per pair one 32-byte load of `[x, y, z, R]` for i and j
/// and of the shift row; `(a - b) - s` in lanes 0–2 and `a + b` in lane 3;
/// four pairs transposed into `d0, d1, d2, reach` vectors; the indices of
/// the pairs within reach stored four at a time ([`COMPACT`]).
///
/// With `PAD` the reach is `R_i + R_j + pad`.
///
/// # Safety
/// AVX2 and POPCNT; `range` is inside `input.pair` and at most `PAIR_BLOCK` long.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn reach_hits_avx2<L, const PAD: bool>(
    input: &PairInput<'_, L>,
    range: std::ops::Range<usize>,
    pad: f64,
    hits: &mut [u32; PAIR_BLOCK],
) -> usize {
    use std::arch::x86_64::*;
    let (xr, shift) = (input.xr, input.shift);
    let mut n_hits = 0usize;
    let (pairs, codes) = (&input.pair[range.clone()], &input.code[range.clone()]);
    let quads = pairs.chunks_exact(4).zip(codes.chunks_exact(4));
    let mut q = range.start;
    for (p4, c4) in quads {
        // SAFETY: the pairs of a `PairInput` index inside `xr` (checked by
        // `PairInput::new`).
        let v = |k: usize| unsafe { pair_row(xr, shift, p4[k], c4[k]) };
        let [d0, d1, d2, reach] = transpose(v(0), v(1), v(2), v(3));
        let reach = if PAD {
            _mm256_add_pd(reach, _mm256_set1_pd(pad))
        } else {
            reach
        };
        let r2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(d0, d0), _mm256_mul_pd(d1, d1)),
            _mm256_mul_pd(d2, d2),
        );
        let within = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(reach, reach));
        let m = _mm256_movemask_pd(within) as usize;
        // SAFETY: 16 bytes from a `[u32; 4]`; n_hits is at most the number
        // of pairs before this quad, so n_hits + 4 <= range.len() <=
        // PAIR_BLOCK: the 16-byte store is inside `hits`.
        unsafe {
            let lanes = _mm_loadu_si128(COMPACT[m].as_ptr().cast());
            let idx = _mm_add_epi32(_mm_set1_epi32(q as i32), lanes);
            _mm_storeu_si128(hits.as_mut_ptr().add(n_hits).cast(), idx);
        }
        n_hits += m.count_ones() as usize;
        q += 4;
    }
    reach_hits_scalar::<L, PAD>(input, q..range.end, pad, n_hits, hits)
}

/// What the pair kernel reads: the law, the particles and a chunk's listed
/// pairs, whose indices are checked once ([`PairInput::new`]) so that the
/// AVX2 loops load the particles without a bounds check per pair.
#[derive(Clone, Copy)]
pub(crate) struct PairInput<'a, L> {
    law: L,
    /// Unwrapped `[x, y, z, R]` per particle.
    xr: &'a [[f64; 4]],
    vel: &'a [[f64; 3]],
    /// `[S_x, S_y, S_z, k gdot Ly]` per image code.
    shift: &'a [[f64; 4]; IMAGE_TABLE],
    pair: &'a [[u32; 2]],
    code: &'a [u8],
}

impl<'a, L> PairInput<'a, L> {
    /// Panics unless every index of `pair` is below `xr.len()` and
    /// `vel.len()` and `code` has one entry per pair (one vectorised pass
    /// over the pairs; the engine uses [`PairList::input`] instead).
    #[cfg(test)]
    pub(crate) fn new(
        law: L,
        xr: &'a [[f64; 4]],
        vel: &'a [[f64; 3]],
        shift: &'a [[f64; 4]; IMAGE_TABLE],
        pair: &'a [[u32; 2]],
        code: &'a [u8],
    ) -> Self {
        Self::checked(law, xr, vel, shift, pair, code, index_bound(pair, false))
    }

    /// Panics unless `bound` (one more than the largest index of `pair`,
    /// [`index_bound`]) fits the particles and `code` has one entry per
    /// pair.
    fn checked(
        law: L,
        xr: &'a [[f64; 4]],
        vel: &'a [[f64; 3]],
        shift: &'a [[f64; 4]; IMAGE_TABLE],
        pair: &'a [[u32; 2]],
        code: &'a [u8],
        bound: u32,
    ) -> Self {
        let fits = pair.is_empty() || (bound != 0 && bound as usize <= xr.len().min(vel.len()));
        assert!(
            fits && code.len() == pair.len(),
            "listed pairs outside the particles"
        );
        PairInput {
            law,
            xr,
            vel,
            shift,
            pair,
            code,
        }
    }

    /// Unwrapped `[x, y, z, R]` per particle.
    pub(crate) fn xr(&self) -> &'a [[f64; 4]] {
        self.xr
    }

    /// The image shift table.
    pub(crate) fn shift(&self) -> &'a [[f64; 4]; IMAGE_TABLE] {
        self.shift
    }

    /// The pairs `[i, j]` and the image code of each.
    pub(crate) fn pairs(&self) -> (&'a [[u32; 2]], &'a [u8]) {
        (self.pair, self.code)
    }

    /// The same law, particles and shift table with the pairs of `list`
    /// (checked against the particles by its bound, O(1)).
    pub(crate) fn with_pairs<'b>(&self, list: &'b PairList) -> PairInput<'b, L>
    where
        L: Copy,
        'a: 'b,
    {
        PairInput::checked(
            self.law, self.xr, self.vel, self.shift, &list.pair, &list.code, list.bound,
        )
    }

    /// The pairs `range` (indices into the result count from
    /// `range.start`); a part of checked pairs is checked.
    pub(crate) fn part(&self, range: std::ops::Range<usize>) -> Self
    where
        L: Copy,
    {
        PairInput {
            pair: &self.pair[range.clone()],
            code: &self.code[range],
            ..*self
        }
    }
}

/// The listed pairs `[i, j]` of a neighbour list and their image codes,
/// with `bound`, one more than the largest particle index of any pair (0
/// when empty), kept true by construction: the vectors change only through
/// [`PairList::edit`], whose guard recomputes `bound` when it drops. So
/// [`PairList::input`] checks the pairs against the particles in O(1) per
/// step instead of one pass over the list ([`PairInput::new`]), which at
/// 1e5 grains read the whole list (3.8 MB) once more every step.
#[derive(Debug, Clone, Default)]
pub(crate) struct PairList {
    pair: Vec<[u32; 2]>,
    code: Vec<u8>,
    bound: u32,
}

/// Mutable access to a [`PairList`]'s vectors; recomputes the index bound
/// on drop.
pub(crate) struct PairListEdit<'a> {
    pub(crate) pair: &'a mut Vec<[u32; 2]>,
    pub(crate) code: &'a mut Vec<u8>,
    bound: &'a mut u32,
    parallel: bool,
}

impl Drop for PairListEdit<'_> {
    fn drop(&mut self) {
        *self.bound = index_bound(self.pair, self.parallel);
    }
}

/// One more than the largest particle index of `pair`, 0 when empty. An
/// index of `u32::MAX` makes it wrap to 0 with pairs present, which
/// [`PairInput`]'s check refuses as outside the particles. With
/// `parallel`, in chunks on the rayon pool (a maximum: the same value).
fn index_bound(pair: &[[u32; 2]], parallel: bool) -> u32 {
    use rayon::prelude::*;
    /// Pairs per chunk of the parallel maximum (256 KiB).
    const CHUNK: usize = 1 << 15;
    if pair.is_empty() {
        0
    } else if parallel {
        let m = pair
            .par_chunks(CHUNK)
            .map(|c| largest_index(c.as_flattened()))
            .max();
        m.unwrap_or(0).wrapping_add(1)
    } else {
        largest_index(pair.as_flattened()).wrapping_add(1)
    }
}

impl PairList {
    /// The pairs `[i, j]`.
    pub(crate) fn pairs(&self) -> &[[u32; 2]] {
        &self.pair
    }

    /// The image code of each pair.
    pub(crate) fn codes(&self) -> &[u8] {
        &self.code
    }

    /// Change the pairs and codes; the bound follows when the guard drops.
    pub(crate) fn edit(&mut self) -> PairListEdit<'_> {
        self.edit_on(false)
    }

    /// [`edit`](Self::edit), the bound recomputed on the rayon pool with
    /// `parallel` (a large list: one read of the whole list).
    pub(crate) fn edit_on(&mut self, parallel: bool) -> PairListEdit<'_> {
        PairListEdit {
            pair: &mut self.pair,
            code: &mut self.code,
            bound: &mut self.bound,
            parallel,
        }
    }

    /// What the pair kernel reads for the whole list. Panics unless every
    /// index is below `xr.len()` and `vel.len()` and every pair has a code
    /// (O(1): the bound is known).
    pub(crate) fn input<'a, L>(
        &'a self,
        law: L,
        xr: &'a [[f64; 4]],
        vel: &'a [[f64; 3]],
        shift: &'a [[f64; 4]; IMAGE_TABLE],
    ) -> PairInput<'a, L> {
        PairInput::checked(law, xr, vel, shift, &self.pair, &self.code, self.bound)
    }
}

/// The largest of `k` (0 if empty): eight at a time with AVX2, whose
/// unsigned maximum SSE2 lacks.
fn largest_index(k: &[u32]) -> u32 {
    #[inline(always)]
    fn fold(k: &[u32]) -> u32 {
        k.iter().fold(0u32, |m, &k| m.max(k))
    }
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn fold_avx2(k: &[u32]) -> u32 {
        fold(k)
    }
    #[cfg(target_arch = "x86_64")]
    if avx2_available() {
        // SAFETY: the CPU has AVX2.
        return unsafe { fold_avx2(k) };
    }
    fold(k)
}

/// What pass 2 does with each pair's force (the engine's scatter); its
/// `apply` must be `#[inline(always)]` so that it is compiled into the
/// AVX2 loop.
pub(crate) trait PairSink {
    /// Whether the AVX2 loop calls [`PairSink::prefetch`] (a constant, so
    /// a sink without it costs nothing).
    const PREFETCH: bool = false;
    /// Pair `q` (`pair[q] = [i, j]`) with `frc` of [`pair_forces`].
    fn apply(&mut self, q: usize, ij: [u32; 2], frc: [f64; 4]);
    /// Pair `ij` is [`PREFETCH_HITS`] hits ahead: hint the lines
    /// [`PairSink::apply`] will write (no effect on any result).
    fn prefetch(&self, _ij: [u32; 2]) {}
}

/// How many pairs within reach ahead pass 2 asks for the second particle's
/// velocity and force lines, with a sink that wants it
/// ([`PairSink::PREFETCH`]): four quads (8, 16 and 32 measured alike at
/// 1e5 grains; docs/performance.md, round 11).
pub(crate) const PREFETCH_HITS: usize = 16;

/// A hint to bring the cache line holding `p` into L1: reads nothing and
/// never faults, for any address (so callers may form it with
/// `wrapping_add`).
#[inline(always)]
pub(crate) fn prefetch<T>(p: *const T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: PREFETCHT0 (SSE, part of x86-64) accesses no memory.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p.cast())
    };
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Sums of pass 2 over the pairs within reach, kept in four lanes: the
/// k-th pair of a call to [`pair_forces`] goes to lane `k % 4` (the engine
/// hands over whole quads until a chunk's last call, so this is the k-th
/// pair of the chunk), with and without AVX2 (so the same bits), and
/// [`PairSums::total`] adds the lanes
/// in a fixed order. "Touching" is every pair within reach, or with
/// `CLAMP` those with a positive law force.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(crate) struct PairSums {
    pub contacts: u64,
    /// Summed overlap of the touching pairs (m).
    pub overlap: [f64; 4],
    /// Largest overlap of a touching pair, and of any pair within reach (m).
    pub overlap_max: f64,
    pub reach_max: f64,
    /// Virial `sum r_ij F_ij` of the touching pairs (N m): xx, xy, xz, yy,
    /// yz, zz.
    pub virial: [[f64; 4]; 6],
}

impl PairSums {
    /// `(l0 + l1) + (l2 + l3)`.
    fn total(l: [f64; 4]) -> f64 {
        (l[0] + l[1]) + (l[2] + l[3])
    }

    /// The summed overlap.
    pub fn overlap_sum(&self) -> f64 {
        Self::total(self.overlap)
    }

    /// The symmetric virial, row-major 3x3.
    pub fn virial(&self) -> [[f64; 3]; 3] {
        let w = self.virial.map(Self::total);
        [[w[0], w[1], w[2]], [w[1], w[3], w[4]], [w[2], w[4], w[5]]]
    }

    /// Add one pair to lane `lane` (scalar; the AVX2 loop does the same
    /// per lane, with non-touching lanes adding exactly zero).
    #[inline(always)]
    fn add<const CLAMP: bool>(&mut self, lane: usize, geo: [f64; 4], frc: [f64; 4]) {
        let (d, x, f) = ([geo[0], geo[1], geo[2]], geo[3], [frc[0], frc[1], frc[2]]);
        if CLAMP && x > self.reach_max {
            self.reach_max = x;
        }
        if !CLAMP || frc[3] > 0.0 {
            self.contacts += 1;
            self.overlap[lane] += x;
            if x > self.overlap_max {
                self.overlap_max = x;
            }
            let w = &mut self.virial;
            w[0][lane] += d[0] * f[0];
            w[1][lane] += d[0] * f[1];
            w[2][lane] += d[0] * f[2];
            w[3][lane] += d[1] * f[1];
            w[4][lane] += d[1] * f[2];
            w[5][lane] += d[2] * f[2];
        }
    }
}

/// Pass 2 of the pair kernel ([`crate::engine`]) for the listed pairs
/// `hits` (indices into `pair`, within reach): calls
/// `sink.apply(q, pair[q], frc)` for each, in order, with
/// `frc = [F0, F1, F2, raw]` (the force on i, `F = (fm / |r|) r_ij`, and
/// the law's force `raw = F(x, xdot)`; `fm = raw`, or with `CLAMP` `raw`
/// where positive and 0 elsewhere), and adds the pairs to `sums`. Here
/// `r_ij = x_i - x_j - S(code)`, the overlap `x = R_i + R_j - |r_ij|`, and
/// `xdot = -(v_ij . r_ij) / |r_ij|` with
/// `v_ij = v_i - v_j - (k gdot Ly, 0, 0)` (paper Eq. 1; the Lees–Edwards
/// velocity jump in the shift row).
///
/// With AVX2, four pairs per instruction (same operations and order per
/// lane, so the same bits as the scalar loop; unit test
/// `simd_and_scalar_pair_forces_agree`).
#[inline(always)]
pub(crate) fn pair_forces<L: NormalLaw, S: PairSink, const CLAMP: bool>(
    simd: bool,
    input: &PairInput<'_, L>,
    hits: &[u32],
    sums: &mut PairSums,
    mut sink: S,
) -> S {
    // One check for the whole call (a vectorised maximum) instead of two
    // per pair (its pair and its code) in the AVX2 loop.
    assert!(
        hits.is_empty() || (largest_index(hits) as usize) < input.pair.len(),
        "a pair within reach outside the listed pairs"
    );
    #[cfg(target_arch = "x86_64")]
    if simd {
        // SAFETY: `simd` is only set when the CPU has AVX2 (`avx2_available`);
        // every hit indexes `input.pair` and `input.code` (equal lengths,
        // `PairInput`), checked above.
        return unsafe { pair_forces_avx2::<L, S, CLAMP>(input, hits, sums, sink) };
    }
    let _ = simd;
    for (h, &q) in hits.iter().enumerate() {
        let (geo, frc) = pair_force_scalar::<L, CLAMP>(input, q as usize);
        sink.apply(q as usize, input.pair[q as usize], frc);
        sums.add::<CLAMP>(h % 4, geo, frc);
    }
    sink
}

/// One pair of [`pair_forces`], scalar: `[d0, d1, d2, x]` and `frc`.
#[inline(always)]
fn pair_force_scalar<L: NormalLaw, const CLAMP: bool>(
    input: &PairInput<'_, L>,
    q: usize,
) -> ([f64; 4], [f64; 4]) {
    let [i, j] = input.pair[q];
    let (i, j) = (i as usize, j as usize);
    let a = &input.xr[i];
    let b = &input.xr[j];
    let s = &input.shift[input.code[q] as usize & (IMAGE_TABLE - 1)];
    let d = [a[0] - b[0] - s[0], a[1] - b[1] - s[1], a[2] - b[2] - s[2]];
    let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
    let reach = a[3] + b[3];
    let dist = r2.sqrt();
    let x = reach - dist;
    let inv = 1.0 / dist;
    let vi = &input.vel[i];
    let vj = &input.vel[j];
    let dv = [vi[0] - vj[0] - s[3], vi[1] - vj[1], vi[2] - vj[2]];
    let xdot = -(dv[0] * d[0] + dv[1] * d[1] + dv[2] * d[2]) * inv;
    let raw = input.law.force(x, xdot);
    // (Comparisons rather than f64::max: no NaN fix-up code; a NaN force
    // fails the finite checks of the next drift.)
    let fm = if CLAMP && (raw <= 0.0 || raw.is_nan()) {
        0.0
    } else {
        raw
    };
    let g = fm * inv;
    ([d[0], d[1], d[2], x], [g * d[0], g * d[1], g * d[2], raw])
}

/// AVX2 [`pair_forces`]: per pair 32-byte loads of `[x, y, z, R]` (i, j)
/// and of the shift row and 24-byte loads of the velocities; four pairs
/// transposed into component vectors, the forces transposed back into rows
/// for `apply`, the sums kept in vectors (lane k = the k-th pair of a
/// quad, as in the scalar loop); the last `hits.len() % 4` pairs scalar.
///
/// # Safety
/// AVX2 and POPCNT; every entry of `hits` is below `input.pair.len()`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,popcnt")]
unsafe fn pair_forces_avx2<L: NormalLaw, S: PairSink, const CLAMP: bool>(
    input: &PairInput<'_, L>,
    hits: &[u32],
    sums: &mut PairSums,
    mut sink: S,
) -> S {
    use std::arch::x86_64::*;
    #[inline(always)]
    fn lanes(v: __m256d) -> [f64; 4] {
        let mut out = [0.0; 4];
        // SAFETY: 32 bytes into a `[f64; 4]`.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
        out
    }
    #[inline(always)]
    fn vector(a: [f64; 4]) -> __m256d {
        // SAFETY: 32 bytes from a `[f64; 4]`.
        unsafe { _mm256_loadu_pd(a.as_ptr()) }
    }
    // `v_i - v_j - (k gdot Ly, 0, 0)` as `[dv0, dv1, dv2, 0]`; `x - 0 = x`
    // exactly, so lanes 1 and 2 are the scalar `v_i - v_j`.
    #[inline(always)]
    unsafe fn dv_row(vel: &[[f64; 3]], [i, j]: [u32; 2], s: &[f64; 4]) -> __m256d {
        // SAFETY: i, j < vel.len() (the caller); then 16 bytes at v[0] and
        // 8 at v[2], inside each array.
        unsafe {
            let (vi, vj) = (vel.get_unchecked(i as usize), vel.get_unchecked(j as usize));
            let load3 = |p: &[f64; 3]| {
                let xy = _mm_loadu_pd(p.as_ptr());
                let z = _mm_load_sd(p.as_ptr().add(2));
                _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(xy), z)
            };
            _mm256_sub_pd(
                _mm256_sub_pd(load3(vi), load3(vj)),
                _mm256_set_pd(0.0, 0.0, 0.0, s[3]),
            )
        }
    }
    // Written out, not `array::map`: a generic function compiled without
    // AVX2, which took the vectors through memory and called the store
    // intrinsic out of line (2.8 % of the paper scene's step in round 8).
    let v = &sums.virial;
    let mut w = [
        vector(v[0]),
        vector(v[1]),
        vector(v[2]),
        vector(v[3]),
        vector(v[4]),
        vector(v[5]),
    ];
    let mut overlap = vector(sums.overlap);
    let (mut overlap_max, mut reach_max) = (_mm256_setzero_pd(), _mm256_setzero_pd());
    let mut contacts = 0u64;
    let quads = hits.chunks_exact(4);
    let tail = quads.remainder();
    for (n4, h4) in quads.enumerate() {
        if S::PREFETCH {
            // At large N the second particle's lines of a pair come from
            // memory (a layer of cells ahead of the row).
            let ahead = 4 * n4 + PREFETCH_HITS;
            for &h in hits.get(ahead..ahead + 4).unwrap_or(&[]) {
                // SAFETY: every hit is below `pair.len()` (the caller).
                let ij = unsafe { *input.pair.get_unchecked(h as usize) };
                prefetch(input.vel.as_ptr().wrapping_add(ij[1] as usize));
                sink.prefetch(ij);
            }
        }
        let q4 = [
            h4[0] as usize,
            h4[1] as usize,
            h4[2] as usize,
            h4[3] as usize,
        ];
        // SAFETY: every hit is below `pair.len() == code.len()` (the caller).
        let (p4, c4) = unsafe {
            (
                q4.map(|q| *input.pair.get_unchecked(q)),
                q4.map(|q| *input.code.get_unchecked(q)),
            )
        };
        let s4 = c4.map(|c| &input.shift[c as usize & (IMAGE_TABLE - 1)]);
        // SAFETY: the pairs of a `PairInput` index inside `xr` and `vel`
        // (checked by `PairInput::new` or `PairList::input`).
        let row = |k: usize| unsafe { pair_row(input.xr, input.shift, p4[k], c4[k]) };
        let [d0, d1, d2, reach] = transpose(row(0), row(1), row(2), row(3));
        let dv = |k: usize| unsafe { dv_row(input.vel, p4[k], s4[k]) };
        let [v0, v1, v2, _] = transpose(dv(0), dv(1), dv(2), dv(3));
        let r2 = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(d0, d0), _mm256_mul_pd(d1, d1)),
            _mm256_mul_pd(d2, d2),
        );
        let dist = _mm256_sqrt_pd(r2);
        let x = _mm256_sub_pd(reach, dist);
        let inv = _mm256_div_pd(_mm256_set1_pd(1.0), dist);
        let dot = _mm256_add_pd(
            _mm256_add_pd(_mm256_mul_pd(v0, d0), _mm256_mul_pd(v1, d1)),
            _mm256_mul_pd(v2, d2),
        );
        // -(dot) * inv: the sign flip is exact.
        let xdot = _mm256_mul_pd(_mm256_xor_pd(dot, _mm256_set1_pd(-0.0)), inv);
        let raw = vector(input.law.force_lanes(lanes(x), lanes(xdot)));
        let positive = _mm256_cmp_pd::<_CMP_GT_OQ>(raw, _mm256_setzero_pd());
        let fm = if CLAMP {
            _mm256_and_pd(raw, positive)
        } else {
            raw
        };
        let g = _mm256_mul_pd(fm, inv);
        let (f0, f1, f2) = (
            _mm256_mul_pd(g, d0),
            _mm256_mul_pd(g, d1),
            _mm256_mul_pd(g, d2),
        );
        let [t0, t1, t2, t3] = transpose(f0, f1, f2, raw);
        let frc = [lanes(t0), lanes(t1), lanes(t2), lanes(t3)];
        for k in 0..4 {
            sink.apply(q4[k], p4[k], frc[k]);
        }
        // The sums: non-touching lanes add +0.0 (exact: the sums are never
        // -0.0) and take the maximum with 0; max(a, b) returns b when a is
        // NaN, as the scalar comparison skips it.
        let touch = |v: __m256d| if CLAMP { _mm256_and_pd(v, positive) } else { v };
        if CLAMP {
            reach_max = _mm256_max_pd(x, reach_max);
            contacts += _mm256_movemask_pd(positive).count_ones() as u64;
        } else {
            contacts += 4;
        }
        let xt = touch(x);
        overlap = _mm256_add_pd(overlap, xt);
        overlap_max = _mm256_max_pd(xt, overlap_max);
        let products = [
            _mm256_mul_pd(d0, f0),
            _mm256_mul_pd(d0, f1),
            _mm256_mul_pd(d0, f2),
            _mm256_mul_pd(d1, f1),
            _mm256_mul_pd(d1, f2),
            _mm256_mul_pd(d2, f2),
        ];
        for (w, p) in w.iter_mut().zip(products) {
            *w = _mm256_add_pd(*w, touch(p));
        }
    }
    for (s, w) in sums.virial.iter_mut().zip(w) {
        *s = lanes(w);
    }
    sums.overlap = lanes(overlap);
    sums.contacts += contacts;
    for m in lanes(overlap_max) {
        if m > sums.overlap_max {
            sums.overlap_max = m;
        }
    }
    for m in lanes(reach_max) {
        if m > sums.reach_max {
            sums.reach_max = m;
        }
    }
    for (h, &q) in tail.iter().enumerate() {
        let (geo, frc) = pair_force_scalar::<L, CLAMP>(input, q as usize);
        sink.apply(q as usize, input.pair[q as usize], frc);
        sums.add::<CLAMP>(h, geo, frc);
    }
    sink
}

/// One run of candidates for [`scan_candidates`]: particles `start..end`
/// (cell order) seen through image code `code`, with `o = x_i - S(code)`.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct CandidateRun {
    pub start: usize,
    pub end: usize,
    pub o: [f64; 3],
    pub code: u8,
}

/// Append to `out` the keys `(j << 8) | code` of the particles `j` of each
/// run (cell order: `sorted_xr[j]` is `[x, y, z, R]` of particle j) with
/// `|o - x_j|^2 < (ra + R_j)^2`, where `ra = R_i + skin`, in run order.
/// `sorted_xr` must extend at least 3 entries past every run's end (the
/// AVX2 path reads whole groups of four and masks the lanes past the end).
#[inline]
pub(crate) fn scan_candidates(
    simd: bool,
    sorted_xr: &[[f64; 4]],
    runs: &[CandidateRun],
    ra: f64,
    out: &mut Vec<u64>,
) {
    #[cfg(target_arch = "x86_64")]
    if simd {
        // SAFETY: `simd` is only set when the CPU has AVX2 (`avx2_available`).
        return unsafe { scan_candidates_avx2(sorted_xr, runs, ra, out) };
    }
    let _ = simd;
    for r in runs {
        for (b, j) in sorted_xr[r.start..r.end].iter().zip(r.start as u64..) {
            if within_cutoff(r.o, ra, b) {
                out.push((j << 8) | r.code as u64);
            }
        }
    }
}

/// The build's scalar test for one candidate `b = [x_j, R_j]`:
/// `|o - x_j|^2 < (ra + R_j)^2` (the order the AVX2 lanes follow).
#[inline(always)]
pub(crate) fn within_cutoff(o: [f64; 3], ra: f64, b: &[f64; 4]) -> bool {
    let d = [o[0] - b[0], o[1] - b[1], o[2] - b[2]];
    let reach = ra + b[3];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2] < reach * reach
}

/// AVX2 [`scan_candidates`]: with `v = [o, ra]` and `b = [x_j, R_j]`,
/// `v - b` in lanes 0–2 (`o - x_j`) and `v + b` in lane 3 (`ra + R_j`) per
/// candidate, four candidates transposed; keys written branch-free into
/// reserved capacity.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn scan_candidates_avx2(
    sorted_xr: &[[f64; 4]],
    runs: &[CandidateRun],
    ra: f64,
    out: &mut Vec<u64>,
) {
    use std::arch::x86_64::*;
    // Room for every candidate rounded up to whole groups of four.
    let room: usize = runs.iter().map(|r| (r.end - r.start).div_ceil(4) * 4).sum();
    out.reserve(room);
    let len0 = out.len();
    let spare = &mut out.spare_capacity_mut()[..room];
    let mut n = 0usize;
    for r in runs {
        let ov = _mm256_set_pd(ra, r.o[2], r.o[1], r.o[0]);
        let code = r.code as u64;
        let mut s = r.start;
        while s < r.end {
            let row = |k: usize| {
                let b = &sorted_xr[s + k];
                // SAFETY: a whole `[f64; 4]` (32 bytes).
                let b = unsafe { _mm256_loadu_pd(b.as_ptr()) };
                let t = _mm256_sub_pd(ov, b);
                let u = _mm256_add_pd(ov, b);
                _mm256_blend_pd::<0b1000>(t, u)
            };
            let [d0, d1, d2, reach] = transpose(row(0), row(1), row(2), row(3));
            let r2 = _mm256_add_pd(
                _mm256_add_pd(_mm256_mul_pd(d0, d0), _mm256_mul_pd(d1, d1)),
                _mm256_mul_pd(d2, d2),
            );
            let within = _mm256_cmp_pd::<_CMP_LT_OQ>(r2, _mm256_mul_pd(reach, reach));
            // Lanes past the end of the run are not candidates.
            let valid = (1usize << (r.end - s).min(4)) - 1;
            let m = _mm256_movemask_pd(within) as usize & valid;
            for k in 0..4 {
                // n < room: at most the lanes before this one were kept.
                spare[n].write((((s + k) as u64) << 8) | code);
                n += (m >> k) & 1;
            }
            s += 4;
        }
    }
    // SAFETY: the first n entries of the spare capacity were written.
    unsafe { out.set_len(len0 + n) };
}

/// Step constants of [`gather_kick_drift`].
#[derive(Debug, Clone, Copy)]
pub(crate) struct KickDrift {
    /// Shear rate (1/s).
    pub gdot: f64,
    /// Half the box height (m).
    pub half_ly: f64,
    /// dt/2 and dt (s).
    pub half_dt: f64,
    pub dt: f64,
}

/// The engine's particle pass "gather, closing half kick,
/// opening half kick, drift" over one chunk, last particle first, with AVX2
/// (one particle's three components per instruction, the scalar operations
/// in the scalar order: the same bits): `F = force`,
/// `a = F / m` (not stored), `v = (v + a dt/2) + a dt/2`,
/// then `force` set to +0.0 (for the next pair pass),
/// `D += (v - u x̂) dt` with `u = gdot (y - Ly/2)`, `x += v dt`. Returns the
/// largest `|D|^2` (the same bits), a finiteness check (the sum of
/// every drifted coordinate and velocity (and radius), in lanes, of which
/// only the finiteness is used) and a bound on the squared peculiar speeds
/// `|v - u x̂|^2`: the sum over components of the largest square of each
/// (the same bits); or None without AVX2 (the caller then runs its scalar
/// loop). Checked against the scalar pass to the bit
/// by the engine's unit test
/// `the_four_wide_particle_pass_gives_the_scalar_bits`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn gather_kick_drift(
    simd: bool,
    k: KickDrift,
    force: &mut [[f64; 3]],
    inv_mass: &[f64],
    vel: &mut [[f64; 3]],
    xr: &mut [[f64; 4]],
    disp: &mut [[f64; 3]],
) -> Option<(f64, f64, f64)> {
    #[cfg(target_arch = "x86_64")]
    if simd {
        // SAFETY: `simd` is only set when the CPU has AVX2 (`avx2_available`).
        return Some(unsafe { gather_kick_drift_avx2(k, force, inv_mass, vel, xr, disp) });
    }
    let _ = (simd, k, force, inv_mass, vel, xr, disp);
    None
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn gather_kick_drift_avx2(
    k: KickDrift,
    force: &mut [[f64; 3]],
    inv_mass: &[f64],
    vel: &mut [[f64; 3]],
    xr: &mut [[f64; 4]],
    disp: &mut [[f64; 3]],
) -> (f64, f64, f64) {
    use std::arch::x86_64::*;
    // `[x, y, z, 0]` from a `[f64; 3]` and back.
    #[inline(always)]
    fn load3(p: &[f64; 3]) -> __m256d {
        // SAFETY: 16 bytes at p[0] and 8 at p[2], inside the array.
        unsafe {
            let xy = _mm_loadu_pd(p.as_ptr());
            let z = _mm_load_sd(p.as_ptr().add(2));
            _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(xy), z)
        }
    }
    #[inline(always)]
    fn store3(p: &mut [f64; 3], v: __m256d) {
        // SAFETY: 16 bytes at p[0] and 8 at p[2], inside the array.
        unsafe {
            _mm_storeu_pd(p.as_mut_ptr(), _mm256_castpd256_pd128(v));
            _mm_store_sd(p.as_mut_ptr().add(2), _mm256_extractf128_pd::<1>(v));
        }
    }
    #[inline(always)]
    fn lanes(v: __m256d) -> [f64; 4] {
        let mut out = [0.0; 4];
        // SAFETY: 32 bytes into a `[f64; 4]`.
        unsafe { _mm256_storeu_pd(out.as_mut_ptr(), v) };
        out
    }
    let len = vel.len();
    let (force, inv_mass) = (&mut force[..len], &inv_mass[..len]);
    let (xr, disp) = (&mut xr[..len], &mut disp[..len]);
    let (h, dt) = (_mm256_set1_pd(k.half_dt), _mm256_set1_pd(k.dt));
    // Largest squared displacement (lane 0); sum of every drifted
    // coordinate and velocity, per lane (only its finiteness is used).
    let (mut max2, mut check) = (_mm_setzero_pd(), _mm256_setzero_pd());
    let mut speed2 = _mm256_setzero_pd();
    // Last particle first (the engine's "Sweep directions").
    for p in (0..len).rev() {
        let f = load3(&force[p]);
        // Cleared for the next pair pass while the line is in cache.
        force[p] = [0.0; 3];
        let a = _mm256_mul_pd(f, _mm256_set1_pd(inv_mass[p]));
        let ah = _mm256_mul_pd(a, h);
        let v = _mm256_add_pd(_mm256_add_pd(load3(&vel[p]), ah), ah);
        // SAFETY: a whole `[f64; 4]` (32 bytes).
        let r = unsafe { _mm256_loadu_pd(xr[p].as_ptr()) };
        let u = k.gdot * (xr[p][1] - k.half_ly);
        let peculiar = _mm256_sub_pd(v, _mm256_set_pd(0.0, 0.0, 0.0, u));
        let d = _mm256_add_pd(load3(&disp[p]), _mm256_mul_pd(peculiar, dt));
        // Lane 3 of v is 0: the radius R + 0 dt stays R.
        let r = _mm256_add_pd(r, _mm256_mul_pd(v, dt));
        // SAFETY: a whole `[f64; 4]` (32 bytes).
        unsafe { _mm256_storeu_pd(xr[p].as_mut_ptr(), r) };
        store3(&mut vel[p], v);
        store3(&mut disp[p], d);
        // (dd0 + dd1) + dd2 in lane 0, as the scalar sum; max_sd keeps
        // max2 when d2 is NaN, as the scalar comparison does.
        let dd = _mm256_mul_pd(d, d);
        let lo = _mm256_castpd256_pd128(dd);
        let d01 = _mm_add_sd(lo, _mm_unpackhi_pd(lo, lo));
        let d2 = _mm_add_sd(d01, _mm256_extractf128_pd::<1>(dd));
        max2 = _mm_max_sd(d2, max2);
        // Per component (lane 3 of `peculiar` is 0 - 0).
        speed2 = _mm256_max_pd(_mm256_mul_pd(peculiar, peculiar), speed2);
        check = _mm256_add_pd(check, _mm256_add_pd(r, v));
    }
    let (c, v) = (lanes(check), lanes(speed2));
    (
        _mm_cvtsd_f64(max2),
        (c[0] + c[1]) + (c[2] + c[3]),
        (v[0] + v[1]) + v[2],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::contact::NormalLaw;
    use crate::engine::{IMAGE_TABLE, PAIR_BLOCK};

    /// Uniform numbers in [0, 1) (xorshift; deterministic).
    fn uniform(mut seed: u64) -> impl FnMut() -> f64 {
        move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// `n` particles `[x, y, z, R]` uniform in a cube of side `side` with
    /// radii uniform in `[r0, r0 + 0.1)`.
    fn particles(rnd: &mut impl FnMut() -> f64, n: usize, side: f64, r0: f64) -> Vec<[f64; 4]> {
        (0..n)
            .map(|_| [rnd() * side, rnd() * side, rnd() * side, r0 + 0.1 * rnd()])
            .collect()
    }

    /// Random pairs around contact (some exactly at reach): the AVX2 path
    /// finds exactly the scalar path's pairs, for every block length.
    #[test]
    fn simd_and_scalar_find_the_same_pairs() {
        let n = 300;
        let mut xr = particles(&mut uniform(0x9e37_79b9_7f4a_7c15), n, 3.0, 0.45);
        // A pair exactly touching (r2 == reach^2 is not within reach).
        xr[0] = [1.0, 1.0, 1.0, 0.5];
        xr[1] = [2.0, 1.0, 1.0, 0.5];
        let mut shift = [[0.0; 4]; IMAGE_TABLE];
        for (c, s) in shift.iter_mut().enumerate().skip(1) {
            *s = [(c % 3) as f64 - 1.0, 0.0, 0.5 * (c % 2) as f64, 7.0];
        }
        let pair: Vec<[u32; 2]> = (0..PAIR_BLOCK as u32)
            .map(|k| {
                if k == 0 {
                    [0, 1]
                } else {
                    [(k * 7) % n as u32, (k * 13 + 1) % n as u32]
                }
            })
            .collect();
        let code: Vec<u8> = (0..PAIR_BLOCK).map(|k| (k % 45) as u8).collect();
        let vel = vec![[0.0; 3]; n];
        let input = PairInput::new((), &xr, &vel, &shift, &pair, &code);
        let mut within = 0;
        for len in [0, 1, 3, 4, 5, 17, 100, PAIR_BLOCK] {
            for start in [0, 1, 3, 4] {
                let range = start.min(len)..len;
                let (mut a, mut b) = ([0u32; PAIR_BLOCK], [0u32; PAIR_BLOCK]);
                let na = reach_hits(false, &input, range.clone(), &mut a);
                let nb = reach_hits(avx2_available(), &input, range, &mut b);
                assert_eq!(a[..na], b[..nb], "pairs {start}..{len}");
                if start == 0 {
                    within = na;
                }
            }
        }
        // The test means something: some pairs are within reach, some not,
        // and the exactly touching pair is not.
        assert!(within > 10 && within < PAIR_BLOCK - 10, "{within}");
        let mut h = [0u32; PAIR_BLOCK];
        assert_eq!(reach_hits(false, &input, 0..1, &mut h), 0);
    }

    /// Records what pass 2 hands to the engine (as bits), checking the pair.
    struct Record<'a>(Vec<(usize, [u64; 4])>, &'a [[u32; 2]]);

    impl PairSink for Record<'_> {
        fn apply(&mut self, q: usize, ij: [u32; 2], frc: [f64; 4]) {
            assert_eq!(self.1[q], ij);
            self.0.push((q, frc.map(f64::to_bits)));
        }
    }

    /// The pairs and sums of two calls over `hits` (the second adds to the
    /// first's sums), as bits.
    type Recorded = (Vec<(usize, [u64; 4])>, Vec<u64>);

    fn record<L: NormalLaw, const CLAMP: bool>(
        simd: bool,
        input: &PairInput<'_, L>,
        hits: &[u32],
    ) -> Recorded {
        let mut sums = PairSums::default();
        let r = Record(Vec::new(), input.pair);
        let r = pair_forces::<L, _, CLAMP>(simd, input, hits, &mut sums, r);
        let r = pair_forces::<L, _, CLAMP>(simd, input, hits, &mut sums, r);
        let mut bits = vec![
            sums.contacts,
            sums.overlap_max.to_bits(),
            sums.reach_max.to_bits(),
        ];
        bits.extend(
            sums.overlap
                .iter()
                .chain(sums.virial.as_flattened())
                .map(|v| v.to_bits()),
        );
        (r.0, bits)
    }

    /// Pass 2 four pairs at a time gives the scalar loop's bits for every
    /// law, with and without clamping, for hit lists of every length
    /// modulo 4 (the tail is scalar), with receding pairs whose damped
    /// force is attractive (clamped to zero).
    #[test]
    fn simd_and_scalar_pair_forces_agree() {
        use crate::contact::{Hertz, Linear, PowerLaw};
        let n = 300;
        let mut rnd = uniform(0x5851_f42d_4c95_7f2d);
        let xr = particles(&mut rnd, n, 2.0, 0.45);
        let vel: Vec<[f64; 3]> = (0..n)
            .map(|_| [rnd() - 0.5, rnd() - 0.5, rnd() - 0.5].map(|v| 400.0 * v))
            .collect();
        let mut shift = [[0.0; 4]; IMAGE_TABLE];
        for (c, s) in shift.iter_mut().enumerate().skip(1) {
            *s = [
                (c % 3) as f64 - 1.0,
                0.0,
                0.5 * (c % 2) as f64,
                7.0 * (c % 4) as f64,
            ];
        }
        let pair: Vec<[u32; 2]> = (0..PAIR_BLOCK as u32)
            .map(|k| [(k * 7) % n as u32, (k * 13 + 1) % n as u32])
            .collect();
        let code: Vec<u8> = (0..PAIR_BLOCK).map(|k| (k % 45) as u8).collect();
        let mut hits = [0u32; PAIR_BLOCK];
        let all = PairInput::new((), &xr, &vel, &shift, &pair, &code);
        let nh = reach_hits(false, &all, 0..PAIR_BLOCK, &mut hits);
        assert!(nh > 40, "{nh} pairs within reach");
        fn check<L: NormalLaw>(
            law: L,
            xr: &[[f64; 4]],
            vel: &[[f64; 3]],
            shift: &[[f64; 4]; IMAGE_TABLE],
            pair: &[[u32; 2]],
            code: &[u8],
            hits: &[u32],
        ) -> (usize, usize) {
            let input = PairInput::new(law, xr, vel, shift, pair, code);
            let (mut attractive, mut repulsive) = (0, 0);
            for len in [0, 1, 2, 3, 4, 5, 6, 7, hits.len() - 1, hits.len()] {
                let h = &hits[..len];
                let a = record::<L, false>(false, &input, h);
                assert_eq!(
                    a,
                    record::<L, false>(avx2_available(), &input, h),
                    "{law:?}, {len} pairs"
                );
                let c = record::<L, true>(false, &input, h);
                assert_eq!(
                    c,
                    record::<L, true>(avx2_available(), &input, h),
                    "{law:?}, clamped, {len} pairs"
                );
                assert_eq!(a.0.len(), 2 * len);
                if len == hits.len() {
                    // Clamping drops the attractive pairs from the sums.
                    assert_eq!(a.1[0], 2 * len as u64);
                    assert!(c.1[0] < a.1[0] && c.1[0] > 0);
                    for (q, bits) in &a.0[..len] {
                        let raw = f64::from_bits(bits[3]);
                        if raw < 0.0 {
                            attractive += 1
                        } else {
                            repulsive += 1
                        }
                        assert!(hits.contains(&(*q as u32)));
                    }
                }
            }
            (attractive, repulsive)
        }
        let laws = (
            Linear::new(100.0, 50.0).unwrap(),
            Hertz::new(100.0, 50.0, 0.25).unwrap(),
            Hertz::new(100.0, 50.0, 0.5).unwrap(),
            Hertz::new(100.0, 50.0, 1.0).unwrap(),
            PowerLaw::new(100.0, 50.0, 1.3, 0.7).unwrap(),
        );
        let h = &hits[..nh];
        let counts = [
            check(laws.0, &xr, &vel, &shift, &pair, &code, h),
            check(laws.1, &xr, &vel, &shift, &pair, &code, h),
            check(laws.2, &xr, &vel, &shift, &pair, &code, h),
            check(laws.3, &xr, &vel, &shift, &pair, &code, h),
            check(laws.4, &xr, &vel, &shift, &pair, &code, h),
        ];
        // Both signs of the law's force occur, so the clamp is exercised.
        for (attractive, repulsive) in counts {
            assert!(attractive > 5 && repulsive > 5, "{attractive} {repulsive}");
        }
    }

    /// A pair index outside the particles is refused before any load.
    #[test]
    #[should_panic(expected = "listed pairs outside the particles")]
    fn pairs_outside_the_particles_are_refused() {
        let xr = vec![[0.0; 4]; 3];
        let vel = vec![[0.0; 3]; 3];
        let shift = [[0.0; 4]; IMAGE_TABLE];
        let _ = PairInput::new((), &xr, &vel, &shift, &[[0, 1], [1, 3]], &[0, 0]);
    }

    /// A pair index past the listed pairs is refused before pass 2 loads
    /// anything (the AVX2 loop reads the pairs unchecked).
    #[test]
    #[should_panic(expected = "a pair within reach outside the listed pairs")]
    fn hits_outside_the_listed_pairs_are_refused() {
        struct Nothing;
        impl PairSink for Nothing {
            #[inline(always)]
            fn apply(&mut self, _: usize, _: [u32; 2], _: [f64; 4]) {}
        }
        let xr = vec![[0.0, 0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 1.0]];
        let vel = vec![[0.0; 3]; 2];
        let shift = [[0.0; 4]; IMAGE_TABLE];
        let (pair, code) = ([[0u32, 1]; 4], [0u8; 4]);
        let law = crate::contact::Linear::new(1.0, 0.0).unwrap();
        let input = PairInput::new(law, &xr, &vel, &shift, &pair, &code);
        let mut sums = PairSums::default();
        let simd = avx2_available();
        let _ = pair_forces::<_, _, false>(simd, &input, &[0, 1, 2, 4], &mut sums, Nothing);
    }

    /// The bound of a pair list follows every edit: a list is accepted for
    /// exactly the particle counts above its largest index, and an edit
    /// that moves an index outside is refused at the next `input`.
    #[test]
    fn a_pair_list_checks_its_bound_after_every_edit() {
        let shift = [[0.0; 4]; IMAGE_TABLE];
        let parts = |n: usize| (vec![[0.0; 4]; n], vec![[0.0; 3]; n]);
        let accepts = |list: &PairList, n: usize| {
            let (xr, vel) = parts(n);
            std::panic::catch_unwind(|| {
                let _ = list.input((), &xr, &vel, &shift);
            })
            .is_ok()
        };
        let mut list = PairList::default();
        assert!(accepts(&list, 0), "an empty list fits no particles");
        {
            let e = list.edit();
            e.pair.extend([[0, 4], [1, 2]]);
            e.code.extend([0, 0]);
        }
        assert_eq!(list.pairs(), &[[0, 4], [1, 2]]);
        assert!(accepts(&list, 5) && accepts(&list, 9));
        assert!(!accepts(&list, 4), "index 4 with 4 particles");
        list.edit().pair[1] = [1, 7];
        assert!(!accepts(&list, 5) && accepts(&list, 8));
        list.edit().pair[1] = [1, u32::MAX];
        assert!(!accepts(&list, 9));
        list.edit().pair.truncate(1);
        assert!(!accepts(&list, 5), "one pair, two codes");
        list.edit().code.truncate(1);
        assert!(accepts(&list, 5));
        let (xr, vel) = parts(5);
        let input = list.input((), &xr, &vel, &shift);
        assert_eq!(input.part(0..1).pair, &[[0, 4]]);
    }

    /// The bound recomputed on the rayon pool (chunks of 2^15 pairs, two
    /// threads) is the serial one: the largest index in any chunk, the
    /// first, a middle or the last, and `u32::MAX` wrapping to 0.
    #[test]
    fn the_parallel_index_bound_is_the_serial_one() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let n = 3 * (1 << 15) + 17;
        let base: Vec<[u32; 2]> = (0..n as u32).map(|k| [k % 1000, k % 1000 + 1]).collect();
        for (at, top) in [
            (0, 5000),
            (40_000, 70_000),
            (n - 1, 123_456),
            (70_000, u32::MAX),
        ] {
            let mut pair = base.clone();
            pair[at] = [3, top];
            let serial = index_bound(&pair, false);
            assert_eq!(serial, top.wrapping_add(1), "pair {at}");
            assert_eq!(
                pool.install(|| index_bound(&pair, true)),
                serial,
                "pair {at}"
            );
        }
        assert_eq!(index_bound(&[], true), 0);
        let mut list = PairList::default();
        {
            let e = list.edit_on(true);
            e.pair.extend_from_slice(&base);
            e.code.resize(n, 0);
        }
        let (xr, vel) = (vec![[0.0; 4]; 1001], vec![[0.0; 3]; 1001]);
        let shift = [[0.0; 4]; IMAGE_TABLE];
        let _ = list.input((), &xr, &vel, &shift);
        let short = std::panic::catch_unwind(|| {
            let _ = list.input((), &xr[..1000], &vel[..1000], &shift);
        });
        assert!(short.is_err(), "index 1000 with 1000 particles");
    }

    /// Runs of every length from 0 to 9 (and padding past the last): the
    /// AVX2 candidate scan keeps exactly the scalar scan's keys, in order.
    #[test]
    fn simd_and_scalar_candidate_scans_agree() {
        let mut rnd = uniform(0x2545_f491_4f6c_dd1d);
        let n = 60;
        let mut xr = particles(&mut rnd, n, 2.0, 0.3);
        xr.extend([[f64::NAN; 4]; 3]);
        let mut runs = Vec::new();
        let mut start = 0;
        for len in 0..10 {
            runs.push(CandidateRun {
                start,
                end: start + len,
                o: [rnd() * 2.0, rnd() * 2.0, rnd() * 2.0],
                code: len as u8,
            });
            start += len;
        }
        assert_eq!(start, 45);
        runs.push(CandidateRun {
            start: n - 3,
            end: n,
            o: xr[n - 1][..3].try_into().unwrap(),
            code: 44,
        });
        let (mut a, mut b) = (vec![7u64], vec![7u64]);
        scan_candidates(false, &xr, &runs, 0.35, &mut a);
        scan_candidates(avx2_available(), &xr, &runs, 0.35, &mut b);
        assert_eq!(a, b);
        // Some candidates are kept and some are not.
        assert!(a.len() > 5 && a.len() < 40, "{}", a.len());
    }
}
