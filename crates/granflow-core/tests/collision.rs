//! The collision lab checked against analytic solutions, the paper's Table 1
//! and Eqs. 6, 8 and 9, and conservation of energy.

use granflow_core::calibrate::{calibrate, restitution};
use granflow_core::collision::{Collision, Method, Outcome};
use granflow_core::contact::{material::*, Hertz, Law, Linear, NormalLaw, PowerLaw, Tension};
use granflow_core::reference::{bridges_ice, ramirez_series, ramirez_v_star};

const D: f64 = 0.01;
const RHO: f64 = 1000.0;
const V0: f64 = 0.6;

fn m_eff() -> f64 {
    sphere_mass(D, RHO) / 2.0
}

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

fn solve<L: NormalLaw>(
    law: L,
    v0: f64,
    tension: Tension,
) -> granflow_core::collision::CollisionResult {
    Collision::new(law, m_eff(), v0, tension)
        .unwrap()
        .solve(Method::default(), true)
        .unwrap()
}

#[test]
fn linear_law_matches_the_analytic_solution_to_1e8() {
    // e from 1 down to 4e-4 (c = 3): relative 1e-8 for e >= 0.1 (Table 1's
    // range), absolute 1e-10 (the solver's velocity tolerance) below.
    for c in [0.0, 0.1, 0.52, 0.91, 1.91, 3.0] {
        for v0 in [1e-5, 0.6, 10.0] {
            let r = solve(Linear::new(1e4, c).unwrap(), v0, Tension::Allowed);
            let e = linear_restitution(c, m_eff(), 1e4);
            let tc = linear_contact_time(c, m_eff(), 1e4).unwrap();
            let err = (r.restitution - e).abs();
            assert!(
                err < 1e-8 * e.max(0.01),
                "c {c} v0 {v0}: e {} vs {e}",
                r.restitution
            );
            assert!(rel(r.contact_time.unwrap(), tc) < 1e-8, "c {c} v0 {v0}: tc");
        }
    }
}

#[test]
fn hertz_elastic_contact_time_and_overlap_match_the_analytic_values() {
    for v0 in [1e-4, 0.6, 5.0] {
        let r = solve(Hertz::new(1e6, 0.0, 0.5).unwrap(), v0, Tension::Allowed);
        let tc = elastic_contact_time(1.5, 1e6, m_eff(), v0);
        let xm = elastic_max_overlap(1.5, 1e6, m_eff(), v0);
        assert!(rel(r.contact_time.unwrap(), tc) < 1e-9, "{v0}");
        assert!(rel(r.max_overlap, xm) < 1e-9, "{v0}");
        assert!(rel(r.max_force, 1e6 * xm.powf(1.5)) < 1e-8, "{v0}");
    }
}

/// Paper Table 1: (e, C linear, C beta = 1/4, C beta = 1/2).
const TABLE1: [(f64, f64, f64, f64); 3] = [
    (0.6, 0.52, 5.80, 75.26),
    (0.4, 0.91, 10.13, 134.09),
    (0.1, 1.91, 21.39, 315.65),
];

#[test]
fn table1_linear_and_quarter_columns_agree_to_the_printed_digits() {
    let m = m_eff();
    for (e, c_lin, c_q, _) in TABLE1 {
        let lin = calibrate(Linear::new(1e4, 0.0).unwrap(), m, V0, Tension::Allowed, e).unwrap();
        assert!((lin.c - c_lin).abs() <= 0.005, "linear e {e}: {}", lin.c);
        let q = calibrate(
            Hertz::new(1e6, 0.0, 0.25).unwrap(),
            m,
            V0,
            Tension::Allowed,
            e,
        )
        .unwrap();
        // Within one unit of the last printed digit (5.8066 is printed 5.80) ...
        assert!((q.c - c_q).abs() <= 0.01, "beta 1/4 e {e}: {}", q.c);
        // ... and the paper's printed C gives the paper's e to its printed digits.
        let e_paper =
            restitution(Hertz::new(1e6, c_q, 0.25).unwrap(), m, V0, Tension::Allowed).unwrap();
        assert!(
            (e_paper - e).abs() < 0.005,
            "e at the paper's C {c_q}: {e_paper}"
        );
        let e_lin = restitution(Linear::new(1e4, c_lin).unwrap(), m, V0, Tension::Allowed).unwrap();
        assert!(
            (e_lin - e).abs() < 0.005,
            "e at the paper's C {c_lin}: {e_lin}"
        );
    }
}

#[test]
fn table1_half_column_is_within_one_and_a_half_percent() {
    // The paper's beta = 1/2 values are about 1% off an exact integration
    // (docs/ji-shen-2006-collisions.md explains why).
    for (e, _, _, c_h) in TABLE1 {
        let h = calibrate(
            Hertz::new(1e6, 0.0, 0.5).unwrap(),
            m_eff(),
            V0,
            Tension::Allowed,
            e,
        )
        .unwrap();
        assert!(rel(h.c, c_h) < 0.015, "beta 1/2 e {e}: {} vs {c_h}", h.c);
        assert!(rel(h.c, c_h) > 0.001, "beta 1/2 e {e}: unexpectedly exact");
    }
}

#[test]
fn elastic_collisions_conserve_energy() {
    let laws = [
        Law::Linear(Linear::new(1e4, 0.0).unwrap()),
        Law::Hertz(Hertz::new(1e6, 0.0, 0.25).unwrap()),
        Law::Power(PowerLaw::new(3e5, 0.0, 1.3, 0.7).unwrap()),
    ];
    for law in laws {
        let r = solve(law, V0, Tension::Allowed);
        assert!(
            (r.restitution - 1.0).abs() < 1e-10,
            "{law:?}: e = {}",
            r.restitution
        );
        let e0 = 0.5 * m_eff() * V0 * V0;
        assert!(r.dissipated_energy.abs() < 1e-9 * e0, "{law:?}");
        let s = r.series.unwrap();
        for i in 0..s.time.len() {
            let en = 0.5 * m_eff() * s.velocity[i].powi(2) + law.elastic_energy(s.overlap[i]);
            assert!(rel(en, e0) < 1e-9, "{law:?} at t = {}", s.time[i]);
        }
        assert!(r.min_force >= -1e-12, "no force reversal without damping");
    }
}

#[test]
fn restitution_is_velocity_independent_exactly_when_eq6_holds() {
    let velocities = [1e-5, 1e-4, 1e-3, 1e-2, 0.1, 0.6, 1.0, 10.0];
    let spread = |law: Law| {
        let es: Vec<f64> = velocities
            .iter()
            .map(|v| restitution(law, m_eff(), *v, Tension::Allowed).unwrap())
            .collect();
        let max = es.iter().cloned().fold(f64::MIN, f64::max);
        let min = es.iter().cloned().fold(f64::MAX, f64::min);
        (max - min, es)
    };
    let lin = Law::Linear(Linear::new(1e4, 0.52).unwrap());
    let quarter = Law::Hertz(Hertz::new(1e6, 5.80, 0.25).unwrap());
    let half = Law::Hertz(Hertz::new(1e6, 75.26, 0.5).unwrap());
    assert!(lin.velocity_independent() && quarter.velocity_independent());
    assert!(!half.velocity_independent());
    assert!(spread(lin).0 < 1e-9, "{:?}", spread(lin));
    assert!(spread(quarter).0 < 1e-9, "{:?}", spread(quarter));
    let (d, es) = spread(half);
    assert!(d > 0.5, "beta = 1/2 should depend strongly on v: {es:?}");
    assert!(es.windows(2).all(|w| w[1] < w[0]), "e falls with v: {es:?}");
}

fn ice() -> (Law, f64) {
    let k = 2f64.sqrt() / 3.0 * 9.1e9 * 0.005f64.sqrt() / (1.0 - 0.28 * 0.28);
    let law = Law::Hertz(Hertz::new(k, damping_from_a(2.35e-5, k), 0.5).unwrap());
    (law, sphere_mass(0.01, 920.0) / 2.0)
}

#[test]
fn ice_restitution_follows_the_bridges_fit_within_five_percent() {
    let (law, m) = ice();
    for i in 0..=20 {
        let v_cm = 0.2 * (25f64).powf(i as f64 / 20.0); // 0.2 .. 5 cm/s
        let e = restitution(law, m, v_cm / 100.0, Tension::Allowed).unwrap();
        let fit = bridges_ice(v_cm);
        assert!(
            rel(e, fit) < 0.05,
            "v = {v_cm} cm/s: e = {e}, Bridges {fit}"
        );
    }
}

#[test]
fn ramirez_series_agrees_at_small_velocity() {
    let (law, m) = ice();
    let v_star = ramirez_v_star(2.35e-5, law.stiffness(), m);
    // The dissipation 1 - e agrees to 1e-3 relative for v/v* <= 1e-4 (the
    // printed coefficients 1.15344, 3/5, ... limit it to ~1e-5 at the
    // smallest velocities); the leading term alone is far worse.
    for ratio in [1e-12, 1e-10, 1e-8, 1e-6, 1e-4] {
        let e = restitution(law, m, ratio * v_star, Tension::Allowed).unwrap();
        let s = ratio.powf(0.2);
        let series = ramirez_series(ratio * v_star, v_star);
        assert!(
            (e - series).abs() < 1e-3 * (1.0 - e),
            "v/v* = {ratio}: {e} vs {series}"
        );
        assert!(
            (e - (1.0 - s)).abs() > 0.1 * (1.0 - e) * s,
            "v/v* = {ratio}"
        );
    }
}

#[test]
fn calibrate_inverts_collide() {
    let m = m_eff();
    let cases = [
        (
            Law::Hertz(Hertz::new(1e6, 7.0, 0.25).unwrap()),
            Tension::Allowed,
            0.6,
        ),
        (
            Law::Hertz(Hertz::new(1e6, 120.0, 0.5).unwrap()),
            Tension::Allowed,
            0.6,
        ),
        (
            Law::Hertz(Hertz::new(1e6, 120.0, 0.5).unwrap()),
            Tension::Allowed,
            0.05,
        ),
        (
            Law::Power(PowerLaw::new(2e5, 3.0, 1.2, 0.3).unwrap()),
            Tension::Allowed,
            1.0,
        ),
        (
            Law::Linear(Linear::new(1e4, 0.7).unwrap()),
            Tension::Clamped,
            0.6,
        ),
        (
            Law::Linear(Linear::new(1e4, 0.7).unwrap()),
            Tension::Allowed,
            0.6,
        ),
    ];
    for (law, tension, v0) in cases {
        let e = restitution(law, m, v0, tension).unwrap();
        let cal = calibrate(law.with_damping(0.0), m, v0, tension, e).unwrap();
        assert!(
            rel(cal.c, law.damping()) < 1e-6,
            "{law:?} {tension:?}: {} vs {}",
            cal.c,
            law.damping()
        );
    }
}

#[test]
fn hard_cases_terminate_with_clear_results() {
    let m = m_eff();
    // Overdamped: no rebound, reported as such, in bounded work.
    for law in [
        Law::Linear(Linear::new(1e4, 100.0).unwrap()),
        Law::Hertz(Hertz::new(1e6, 1e5, 0.5).unwrap()),
        Law::Hertz(Hertz::new(1e6, 1e3, 0.25).unwrap()),
    ] {
        let r = Collision::new(law, m, V0, Tension::Allowed)
            .unwrap()
            .solve(Method::default(), false)
            .unwrap();
        assert_eq!(r.outcome, Outcome::NoRebound, "{law:?}");
        assert_eq!(r.restitution, 0.0);
        assert!(r.contact_time.is_none());
        assert!(r.steps < 1_000_000, "{law:?}: {} steps", r.steps);
    }
    // e = 0.1 with beta = 1/2 (the paper's C = 315.65).
    let e = restitution(
        Hertz::new(1e6, 315.65, 0.5).unwrap(),
        m,
        V0,
        Tension::Allowed,
    )
    .unwrap();
    assert!((e - 0.1).abs() < 0.005, "{e}");
    // Impact velocities over six decades for every law, both tension rules.
    for law in [
        Law::Linear(Linear::new(1e4, 0.52).unwrap()),
        Law::Hertz(Hertz::new(1e6, 5.8, 0.25).unwrap()),
        Law::Hertz(Hertz::new(1e6, 75.26, 0.5).unwrap()),
    ] {
        for v0 in [1e-5, 1e-3, 0.1, 10.0] {
            for tension in [Tension::Allowed, Tension::Clamped] {
                let r = Collision::new(law, m, v0, tension)
                    .unwrap()
                    .solve(Method::default(), false)
                    .unwrap();
                assert!(r.restitution > 0.0 && r.restitution <= 1.0, "{law:?} {v0}");
                if tension == Tension::Clamped {
                    assert!(r.min_force >= 0.0);
                }
            }
        }
    }
}

#[test]
fn clamping_the_tension_raises_the_restitution() {
    for law in [
        Law::Linear(Linear::new(1e4, 0.52).unwrap()),
        Law::Hertz(Hertz::new(1e6, 5.8, 0.25).unwrap()),
        Law::Hertz(Hertz::new(1e6, 75.26, 0.5).unwrap()),
    ] {
        let a = solve(law, V0, Tension::Allowed);
        let c = solve(law, V0, Tension::Clamped);
        assert!(a.min_force < 0.0, "force reversal with damping");
        assert!(c.restitution > a.restitution, "{law:?}");
        assert!(c.contact_time.unwrap() < a.contact_time.unwrap(), "{law:?}");
    }
}

#[test]
fn fixed_step_converges_to_the_adaptive_solution() {
    for law in [
        Law::Linear(Linear::new(1e4, 0.52).unwrap()),
        Law::Hertz(Hertz::new(1e6, 5.8, 0.25).unwrap()),
        Law::Hertz(Hertz::new(1e6, 75.26, 0.5).unwrap()),
    ] {
        let col = Collision::new(law, m_eff(), V0, Tension::Allowed).unwrap();
        let exact = col.solve(Method::default(), false).unwrap().restitution;
        let err = |n: f64| {
            let dt = col.dt_for_steps_per_contact(n).unwrap();
            (col.solve(Method::FixedStep { dt }, false)
                .unwrap()
                .restitution
                - exact)
                .abs()
        };
        // Not monotone at coarse dt (errors of opposite sign cancel), but
        // converging: errors below 2% at t_c/50 and falling from t_c/200 on.
        let (e50, e200, e1000, e5000) = (err(50.0), err(200.0), err(1000.0), err(5000.0));
        assert!(e50 < 0.02 * exact, "{law:?}: {e50}");
        assert!(
            e5000 < e1000 && e1000 < e200,
            "{law:?}: {e200} {e1000} {e5000}"
        );
    }
}

#[test]
fn bad_collision_parameters_are_errors_not_panics() {
    let law = Linear::new(1e4, 0.5).unwrap();
    let e = Collision::new(law, 0.0, 0.6, Tension::Allowed).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid value 0 for `mass_eff`: expected a finite number > 0"
    );
    let e = Collision::new(law, 1e-3, f64::NAN, Tension::Allowed).unwrap_err();
    assert!(e.to_string().contains("`v0`"));
    let col = Collision::new(law, 1e-3, 0.6, Tension::Allowed).unwrap();
    let e = col.solve(Method::FixedStep { dt: 1.0 }, false).unwrap_err();
    assert!(e.to_string().contains("`dt`"), "{e}");
    let e = col
        .solve(Method::Adaptive { rtol: 0.5 }, false)
        .unwrap_err();
    assert!(e.to_string().contains("`rtol`"), "{e}");
    let e = calibrate(law, 1e-3, 0.6, Tension::Allowed, 0.0).unwrap_err();
    assert!(e.to_string().contains("`restitution`"), "{e}");
}
