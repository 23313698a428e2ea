//! Fixed-step integration of a two-body collision with the bulk engine's
//! velocity-Verlet step ([`crate::integrate`]), as a DEM code sees a contact.
//!
//! In a DEM run a contact begins at a random phase within a step; this solver
//! uses the average phase: the grains touch half a step before the first step
//! (`x = -v0 dt/2`, `xdot = v0`, no force yet). Each step kicks by half a step,
//! drifts, evaluates the force at the new overlap and the half-step velocity,
//! and kicks again. The contact ends on the first step whose overlap is `<= 0`
//! (or, with clamped tension, whose raw force is `<= 0`); its duration is the
//! number of steps in contact times `dt`, as a DEM contact counter measures it.

use super::{Collision, CollisionResult, Extremes, Outcome, TimeSeries, NO_REBOUND_RESTITUTION};
use crate::contact::{NormalLaw, Tension};
use crate::error::{Error, Result};
use crate::integrate::{drift, kick};

const MAX_STEPS: u64 = 100_000_000;

pub(super) fn solve<L: NormalLaw>(
    col: &Collision<L>,
    dt: f64,
    record: bool,
) -> Result<CollisionResult> {
    let half_dt = 0.5 * dt;
    let e_floor = NO_REBOUND_RESTITUTION * NO_REBOUND_RESTITUTION * col.impact_energy();
    let (mut x, mut v, mut a) = (-0.5 * col.v0 * dt, col.v0, 0.0);
    let mut ext = Extremes::new();
    let mut series = record.then(TimeSeries::default);
    let mut steps = 0u64;
    loop {
        if steps >= MAX_STEPS {
            return Err(Error::NoConvergence(format!(
                "collision did not end within {MAX_STEPS} steps of dt = {dt:e} s"
            )));
        }
        let v_half = kick(v, a, half_dt);
        x = drift(x, v_half, dt);
        let raw = if x > 0.0 {
            col.law.force(x, v_half)
        } else {
            0.0
        };
        let separated = x <= 0.0 || (col.tension == Tension::Clamped && raw <= 0.0);
        let f = if x > 0.0 { col.tension.apply(raw) } else { 0.0 };
        a = -f / col.m_eff;
        v = kick(v_half, a, half_dt);
        if separated {
            // This step is no longer in contact: the duration is `steps * dt`.
            let t = steps as f64 * dt;
            return Ok(col.finish(Outcome::Rebound, v, x, t, ext, steps, steps + 1, series));
        }
        steps += 1;
        ext.update(x, f);
        if let Some(s) = series.as_mut() {
            s.push(steps as f64 * dt, x, f, v);
        }
        if col.energy(x, v) < e_floor {
            let t = steps as f64 * dt;
            return Ok(col.finish(Outcome::NoRebound, v, x, t, ext, steps, steps, series));
        }
    }
}
