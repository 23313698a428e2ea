//! The Lees–Edwards sheared periodic box (Lees & Edwards 1972; the geometry
//! of LF_DEM's `LeesEdwards` type; DESIGN.md §1.4).
//!
//! Axes: x = flow, y = gradient, z = neutral. The box `[0, Lx) x [0, Ly) x [0, Lz)`
//! is periodic in x and z. Its image above (`y + Ly`) is displaced in x by the
//! offset
//!
//! ```text
//! delta(t) = gdot Ly t   (kept wrapped in [0, Lx))
//! ```
//!
//! and moves at `+gdot Ly` in x; the image below is displaced by `-delta` and
//! moves at `-gdot Ly`. The mean flow is `u_x(y) = gdot (y - Ly/2)`, continuous
//! across the sliding boundary (the velocity jump exactly matches the image
//! motion), so the peculiar velocity `u' = v - u(y) x̂` of a particle does not
//! change when it crosses y = 0 or y = Ly.
//!
//! No ghost particles are needed: the pair geometry takes the image shift.

use crate::error::{non_negative, positive, Result};

/// Lees–Edwards geometry: box lengths, shear rate and the wrapped offset.
///
/// ```
/// use granflow_core::domain::LeesEdwards;
/// let mut le = LeesEdwards::new([1.0, 1.0, 1.0], 2.0).unwrap();
/// le.set_time(0.3); // delta = 2 * 1 * 0.3 = 0.6
/// assert!((le.offset() - 0.6).abs() < 1e-15);
/// // A particle leaving through the top re-enters at the bottom, shifted by
/// // -delta in x and slowed by gdot Ly in x.
/// let (mut r, mut v) = ([0.9, 1.05, 0.5], [1.0, 0.1, 0.0]);
/// le.periodize(&mut r, &mut v);
/// assert!((r[0] - 0.3).abs() < 1e-12 && (r[1] - 0.05).abs() < 1e-12);
/// assert!((v[0] - (1.0 - 2.0)).abs() < 1e-15);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LeesEdwards {
    length: [f64; 3],
    half: [f64; 3],
    shear_rate: f64,
    offset: f64,
}

/// Wrap `x` into `[0, l)`, exact for `x` within a few box lengths.
#[inline(always)]
fn wrap(x: f64, l: f64) -> f64 {
    let mut x = x;
    if x >= l {
        x -= l;
        if x >= l {
            x -= l * (x / l).floor();
        }
    } else if x < 0.0 {
        x += l;
        if x < 0.0 {
            x -= l * (x / l).floor();
        }
    }
    // `-tiny + l` may round to `l`.
    if x >= l {
        0.0
    } else {
        x
    }
}

/// Minimum image of a difference `d` in `(-2l, 2l)` into `[-l/2, l/2]`.
#[inline(always)]
fn min_image(d: f64, l: f64, half: f64) -> f64 {
    let mut d = d;
    if d > half {
        d -= l;
        if d > half {
            d -= l;
        }
    } else if d < -half {
        d += l;
        if d < -half {
            d += l;
        }
    }
    d
}

impl LeesEdwards {
    /// A box of side lengths `length` (m, each > 0) sheared at `shear_rate`
    /// gdot (1/s, >= 0; 0 gives a plain periodic box), at time 0 (offset 0).
    pub fn new(length: [f64; 3], shear_rate: f64) -> Result<Self> {
        for l in length {
            positive("box_size", l)?;
        }
        non_negative("shear_rate", shear_rate)?;
        Ok(LeesEdwards {
            length,
            half: [0.5 * length[0], 0.5 * length[1], 0.5 * length[2]],
            shear_rate,
            offset: 0.0,
        })
    }

    /// Box side lengths `[Lx, Ly, Lz]` (m).
    pub fn length(&self) -> [f64; 3] {
        self.length
    }

    /// Box volume `Lx Ly Lz` (m^3).
    pub fn volume(&self) -> f64 {
        self.length[0] * self.length[1] * self.length[2]
    }

    /// Shear rate gdot (1/s).
    pub fn shear_rate(&self) -> f64 {
        self.shear_rate
    }

    /// Current image offset `delta` in `[0, Lx)` (m).
    pub fn offset(&self) -> f64 {
        self.offset
    }

    /// Set the offset for time `t` (s): `delta = (gdot Ly t) mod Lx`.
    /// Computed from `t` rather than accumulated, so it carries no drift.
    pub fn set_time(&mut self, t: f64) {
        self.offset = wrap(self.shear_rate * self.length[1] * t, self.length[0]);
    }

    /// Set the offset directly (m); wrapped into `[0, Lx)`.
    pub fn set_offset(&mut self, offset: f64) {
        self.offset = wrap(offset, self.length[0]);
    }

    /// Velocity jump `gdot Ly` (m/s) between a particle and its image above.
    #[inline(always)]
    pub fn velocity_jump(&self) -> f64 {
        self.shear_rate * self.length[1]
    }

    /// Mean flow `u_x(y) = gdot (y - Ly/2)` (m/s) at height `y` in `[0, Ly)`.
    #[inline(always)]
    pub fn mean_velocity(&self, y: f64) -> f64 {
        self.shear_rate * (y - self.half[1])
    }

    /// Peculiar velocity `u' = v - gdot (y - Ly/2) x̂` (m/s), unchanged by
    /// [`periodize`](Self::periodize).
    #[inline(always)]
    pub fn peculiar_velocity(&self, pos: &[f64; 3], vel: &[f64; 3]) -> [f64; 3] {
        [vel[0] - self.mean_velocity(pos[1]), vel[1], vel[2]]
    }

    /// Bring a particle back into the primary box. Crossing y = Ly:
    /// `y -= Ly, x -= delta, v_x -= gdot Ly`; crossing y = 0: `y += Ly,
    /// x += delta, v_x += gdot Ly`; then x and z are wrapped periodically.
    /// Non-finite coordinates are left unchanged (the engine reports them).
    #[inline(always)]
    pub fn periodize(&self, pos: &mut [f64; 3], vel: &mut [f64; 3]) {
        let ly = self.length[1];
        let jump = self.velocity_jump();
        if !(pos[0].is_finite() && pos[1].is_finite() && pos[2].is_finite()) {
            return;
        }
        let mut guard = 0;
        while pos[1] >= ly && guard < 64 {
            pos[1] -= ly;
            pos[0] -= self.offset;
            vel[0] -= jump;
            guard += 1;
        }
        while pos[1] < 0.0 && guard < 64 {
            let y = pos[1] + ly;
            if y >= ly {
                // -tiny + Ly rounds to Ly: the particle sits at y = 0.
                pos[1] = 0.0;
                break;
            }
            pos[1] = y;
            pos[0] += self.offset;
            vel[0] += jump;
            guard += 1;
        }
        pos[0] = wrap(pos[0], self.length[0]);
        pos[2] = wrap(pos[2], self.length[2]);
    }

    /// Minimum-image separation `d = r_i - r_j'` (m) of two particles inside
    /// the primary box, `r_j'` the image of j nearest to i, and the y-image
    /// index `k` of that image (`r_j' = r_j + k (delta, Ly, 0) + (m Lx, 0, n Lz)`,
    /// `k` in {-1, 0, 1}, returned as f64).
    ///
    /// `dy > Ly/2` picks the image above (`k = 1`: `dy -= Ly`, `dx -= delta`),
    /// `dy < -Ly/2` the image below (`k = -1`), then x and z take the plain
    /// minimum image. Unique for pairs closer than half the smallest box side.
    #[inline(always)]
    pub fn separation(&self, ri: &[f64; 3], rj: &[f64; 3]) -> ([f64; 3], f64) {
        let mut dx = ri[0] - rj[0];
        let mut dy = ri[1] - rj[1];
        let mut k = 0.0;
        if dy > self.half[1] {
            dy -= self.length[1];
            dx -= self.offset;
            k = 1.0;
        } else if dy < -self.half[1] {
            dy += self.length[1];
            dx += self.offset;
            k = -1.0;
        }
        let dx = min_image(dx, self.length[0], self.half[0]);
        let dz = min_image(ri[2] - rj[2], self.length[2], self.half[2]);
        ([dx, dy, dz], k)
    }

    /// Relative velocity `v_i - v_j'` (m/s) of i and the image `j'` of index
    /// `k` returned by [`separation`](Self::separation): the image moves at
    /// `v_j + k gdot Ly x̂`.
    #[inline(always)]
    pub fn relative_velocity(&self, vi: &[f64; 3], vj: &[f64; 3], k: f64) -> [f64; 3] {
        [
            vi[0] - vj[0] - k * self.velocity_jump(),
            vi[1] - vj[1],
            vi[2] - vj[2],
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_stays_in_range() {
        for x in [-1e-300, -1e-17, 0.0, 0.3, 1.0, 1.0 + 1e-16, 2.5, -2.5, -7.0] {
            let w = wrap(x, 1.0);
            assert!((0.0..1.0).contains(&w), "{x} -> {w}");
        }
    }

    #[test]
    fn separation_is_antisymmetric_and_crossing_keeps_peculiar_velocity() {
        let mut le = LeesEdwards::new([3.0, 2.0, 2.5], 0.7).unwrap();
        le.set_time(5.1);
        let a = [0.2, 1.9, 0.1];
        let b = [2.9, 0.1, 2.4];
        let (d, k) = le.separation(&a, &b);
        let (e, m) = le.separation(&b, &a);
        assert_eq!(k, -m);
        for c in 0..3 {
            assert!((d[c] + e[c]).abs() < 1e-12);
        }
        assert!((d[1] + 0.2).abs() < 1e-12);
        let (mut r, mut v) = ([1.0, -0.01, 1.0], [0.3, -0.2, 0.0]);
        let before = le.peculiar_velocity(&r, &v);
        le.periodize(&mut r, &mut v);
        let after = le.peculiar_velocity(&r, &v);
        for c in 0..3 {
            assert!((before[c] - after[c]).abs() < 1e-12);
        }
    }
}
