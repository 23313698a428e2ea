//! Time integration: the velocity-Verlet (kick–drift–kick) step shared by the
//! bulk engine and the fixed-step collision solver.
//!
//! One step of length `dt`:
//!
//! ```text
//! v(n+1/2) = v(n) + a(n) dt/2          kick
//! x(n+1)   = x(n) + v(n+1/2) dt        drift
//! a(n+1)   = F(x(n+1), v(n+1/2)) / m   forces (damping sees the half-step velocity)
//! v(n+1)   = v(n+1/2) + a(n+1) dt/2    kick
//! ```
//!
//! Symplectic and second order for position-only forces; with velocity-dependent
//! damping it is the scheme LAMMPS `fix nve` uses. Its error against the exact
//! collision is measured, not assumed (`docs/collision-speed-vs-error.md`).

/// Half kick `v + a dt/2` (m/s); `half_dt = dt/2` in s, `a` in m/s^2.
///
/// ```
/// assert_eq!(granflow_core::integrate::kick(1.0, -2.0, 0.25), 0.5);
/// ```
#[inline(always)]
pub fn kick(v: f64, a: f64, half_dt: f64) -> f64 {
    v + a * half_dt
}

/// Drift `x + v dt` (m).
///
/// ```
/// assert_eq!(granflow_core::integrate::drift(1.0, 2.0, 0.5), 2.0);
/// ```
#[inline(always)]
pub fn drift(x: f64, v: f64, dt: f64) -> f64 {
    x + v * dt
}
