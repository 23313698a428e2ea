//! Adaptive Dormand–Prince 5(4) integration of a two-body collision with
//! exact event location (Dormand & Prince 1980; Hairer, Nørsett & Wanner,
//! *Solving ODEs I*, §II.5 for the coefficients and step-size control).

use super::{Collision, CollisionResult, Extremes, Outcome, TimeSeries, NO_REBOUND_RESTITUTION};
use crate::contact::{NormalLaw, Tension};
use crate::error::{Error, Result};

const MAX_STEPS: u64 = 10_000_000;

// Butcher tableau of DOPRI5 (the 5th-order solution is the last row: FSAL).
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// Error coefficients: 5th-order minus embedded 4th-order weights.
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

type State = [f64; 2];

/// The collision as a first-order system `y = (x, xdot)`, counting force calls.
struct System<'a, L: NormalLaw> {
    col: &'a Collision<L>,
    evaluations: u64,
}

impl<L: NormalLaw> System<'_, L> {
    fn rhs(&mut self, y: State) -> State {
        self.evaluations += 1;
        [y[1], self.col.acceleration(y[0], y[1])]
    }

    /// One DOPRI5 step of length `h` from `y` with `k1 = rhs(y)`.
    /// Returns the 5th-order state, the error estimate and `rhs` at the new state.
    fn step(&mut self, y: State, k1: State, h: f64) -> (State, State, State) {
        // y + h * sum_j a_j k_j
        let stage = |terms: &[(f64, State)]| -> State {
            let mut out = y;
            for (a, k) in terms {
                out[0] += h * a * k[0];
                out[1] += h * a * k[1];
            }
            out
        };
        let k2 = self.rhs(stage(&[(A21, k1)]));
        let k3 = self.rhs(stage(&[(A31, k1), (A32, k2)]));
        let k4 = self.rhs(stage(&[(A41, k1), (A42, k2), (A43, k3)]));
        let k5 = self.rhs(stage(&[(A51, k1), (A52, k2), (A53, k3), (A54, k4)]));
        let k6 = self.rhs(stage(&[
            (A61, k1),
            (A62, k2),
            (A63, k3),
            (A64, k4),
            (A65, k5),
        ]));
        let mut y1 = y;
        for i in 0..2 {
            y1[i] += h * (B1 * k1[i] + B3 * k3[i] + B4 * k4[i] + B5 * k5[i] + B6 * k6[i]);
        }
        let k7 = self.rhs(y1);
        let mut err = [0.0; 2];
        for i in 0..2 {
            err[i] =
                h * (E1 * k1[i] + E3 * k3[i] + E4 * k4[i] + E5 * k5[i] + E6 * k6[i] + E7 * k7[i]);
        }
        (y1, err, k7)
    }
}

/// Find `h*` in `(lo, hi]` where `g(step(h*))` crosses from `> 0` to `<= 0`
/// (Illinois variant of regula falsi). Returns `h*` and the state there.
fn locate<L: NormalLaw>(
    sys: &mut System<'_, L>,
    y: State,
    k1: State,
    g: impl Fn(State) -> f64,
    g_scale: f64,
    (mut lo, mut g_lo): (f64, f64),
    (mut hi, mut g_hi): (f64, f64),
) -> (f64, State) {
    let mut y_hi = sys.step(y, k1, hi).0;
    let mut side = 0i8;
    for _ in 0..200 {
        if hi - lo <= 4.0 * f64::EPSILON * hi || g_hi.abs() <= 1e-15 * g_scale {
            break;
        }
        let mut c = hi - g_hi * (hi - lo) / (g_hi - g_lo);
        if !(c > lo && c < hi) {
            c = 0.5 * (lo + hi);
        }
        let yc = sys.step(y, k1, c).0;
        let gc = g(yc);
        if gc > 0.0 {
            lo = c;
            g_lo = gc;
            if side == 1 {
                g_hi *= 0.5;
            }
            side = 1;
        } else {
            hi = c;
            g_hi = gc;
            y_hi = yc;
            if side == -1 {
                g_lo *= 0.5;
            }
            side = -1;
        }
    }
    (hi, y_hi)
}

/// Refine a sampled extremum at index `i` by the parabola through its neighbours.
fn parabolic_extremum(t: &[f64], f: &[f64], i: usize) -> f64 {
    if i == 0 || i + 1 >= t.len() {
        return f[i];
    }
    let (d1, d2) = (t[i] - t[i - 1], t[i + 1] - t[i]);
    if d1 <= 0.0 || d2 <= 0.0 {
        return f[i];
    }
    let c = ((f[i - 1] - f[i]) / d1 + (f[i + 1] - f[i]) / d2) / (d1 + d2);
    let b = (f[i + 1] - f[i]) / d2 - c * d2;
    if c == 0.0 {
        return f[i];
    }
    let s = -b / (2.0 * c);
    if s < -d1 || s > d2 {
        return f[i];
    }
    f[i] + b * s + c * s * s
}

pub(super) fn solve<L: NormalLaw>(
    col: &Collision<L>,
    rtol: f64,
    record: bool,
) -> Result<CollisionResult> {
    let x_scale = col.overlap_scale();
    let v_scale = col.v0;
    let f_scale = col.law.elastic_force(x_scale);
    let e_floor = NO_REBOUND_RESTITUTION * NO_REBOUND_RESTITUTION * col.impact_energy();
    let mut sys = System {
        col,
        evaluations: 0,
    };

    let mut t = 0.0;
    let mut y: State = [0.0, col.v0];
    let mut k1 = sys.rhs(y);
    let mut h = 1e-3 * col.time_scale();
    let mut steps = 0u64;

    // Samples of (t, x, F, v) at accepted steps and events.
    let mut samples = TimeSeries::default();
    samples.push(
        t,
        0.0,
        col.tension.apply(col.law.force(0.0, col.v0)),
        col.v0,
    );

    loop {
        if steps >= MAX_STEPS {
            return Err(Error::NoConvergence(format!(
                "collision did not end within {MAX_STEPS} steps (t = {t:e} s)"
            )));
        }
        steps += 1;
        let (y1, err, k7) = sys.step(y, k1, h);
        let norm = (err[0].abs() / (rtol * (x_scale + y[0].abs().max(y1[0].abs()))))
            .max(err[1].abs() / (rtol * (v_scale + y[1].abs().max(y1[1].abs()))));
        if !norm.is_finite() || norm > 1.0 {
            let shrink = if norm.is_finite() {
                (0.9 * norm.powf(-0.2)).max(0.2)
            } else {
                0.2
            };
            h *= shrink;
            continue;
        }

        // Accepted. Does the contact end inside this step?
        let g0 = col.end_event(y[0], y[1]);
        let g1 = col.end_event(y1[0], y1[1]);
        let ends = t > 0.0 && g0 > 0.0 && g1 <= 0.0;
        let g_scale = match col.tension {
            Tension::Allowed => x_scale,
            Tension::Clamped => f_scale,
        };
        let (h_used, y_new) = if ends {
            locate(
                &mut sys,
                y,
                k1,
                |s| col.end_event(s[0], s[1]),
                g_scale,
                (0.0, g0),
                (h, g1),
            )
        } else {
            (h, y1)
        };

        // Maximum overlap (velocity through zero) inside the step.
        if y[1] > 0.0 && y_new[1] <= 0.0 {
            let (hv, yv) = locate(
                &mut sys,
                y,
                k1,
                |s| s[1],
                v_scale,
                (0.0, y[1]),
                (h_used, y_new[1]),
            );
            samples.push(t + hv, yv[0], col.force(yv[0], yv[1]), yv[1]);
        }

        t += h_used;
        let f_new = if ends {
            // The end state: the force just before separation.
            col.tension
                .apply(col.law.force(y_new[0].max(0.0), y_new[1]))
        } else {
            col.force(y_new[0], y_new[1])
        };
        samples.push(t, y_new[0].max(0.0), f_new, y_new[1]);

        if ends {
            return Ok(finish(
                col,
                Outcome::Rebound,
                y_new,
                t,
                samples,
                steps,
                sys.evaluations,
                record,
            ));
        }
        if col.energy(y_new[0], y_new[1]) < e_floor {
            return Ok(finish(
                col,
                Outcome::NoRebound,
                y_new,
                t,
                samples,
                steps,
                sys.evaluations,
                record,
            ));
        }

        y = y_new;
        k1 = k7;
        h *= if norm == 0.0 {
            5.0
        } else {
            (0.9 * norm.powf(-0.2)).clamp(0.2, 5.0)
        };
    }
}

#[allow(clippy::too_many_arguments)]
fn finish<L: NormalLaw>(
    col: &Collision<L>,
    outcome: Outcome,
    y: State,
    t: f64,
    samples: TimeSeries,
    steps: u64,
    evaluations: u64,
    record: bool,
) -> CollisionResult {
    let mut ext = Extremes::new();
    for (x, f) in samples.overlap.iter().zip(&samples.force) {
        ext.update(*x, *f);
    }
    let (i_max, i_min) = argmax_argmin(&samples.force);
    ext.max_force = ext
        .max_force
        .max(parabolic_extremum(&samples.time, &samples.force, i_max));
    ext.min_force = ext
        .min_force
        .min(parabolic_extremum(&samples.time, &samples.force, i_min));
    col.finish(
        outcome,
        y[1],
        y[0],
        t,
        ext,
        steps,
        evaluations,
        record.then_some(samples),
    )
}

fn argmax_argmin(f: &[f64]) -> (usize, usize) {
    let (mut imax, mut imin) = (0, 0);
    for (i, v) in f.iter().enumerate() {
        if *v > f[imax] {
            imax = i;
        }
        if *v < f[imin] {
            imin = i;
        }
    }
    (imax, imin)
}
