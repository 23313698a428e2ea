"""Physics and interface tests of granflow.collide / granflow.calibrate.

Paper parameters (Ji & Shen 2006, Table 1): D = 0.01 m, rho = 1000 kg/m^3,
linear K = 1e4 N/m, Hertz K = 1e6 N/m^1.5, v0 = 0.6 m/s.
"""

import json
import math
import threading

import numpy as np
import pytest

import granflow

D, RHO, V0 = 0.01, 1000.0, 0.6
K_LIN, K_HERTZ = 1e4, 1e6
M_EFF = RHO * math.pi * D**3 / 12.0  # two equal spheres: M / 2
PAPER = dict(diameter=D, density=RHO)


def linear_analytic(c, k=K_LIN, m=M_EFF):
    """Restitution and contact time of the linear spring-dashpot (Eqs. 2-3)."""
    zeta = c / (2.0 * math.sqrt(m * k))
    omega0 = math.sqrt(k / m)
    e = math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))
    tc = math.pi / (omega0 * math.sqrt(1.0 - zeta**2))
    return e, tc


def rel(a, b):
    return abs(a - b) / abs(b)


# --- physics -----------------------------------------------------------------


@pytest.mark.parametrize("c", [0.05, 0.52, 0.91, 1.91])
def test_linear_matches_the_analytic_restitution_and_contact_time(c):
    r = granflow.collide(law="linear", k=K_LIN, c=c, v0=V0, **PAPER)
    e, tc = linear_analytic(c)
    assert r.outcome == "rebound" and r.rebounded
    assert rel(r.restitution, e) < 1e-8
    assert rel(r.contact_time, tc) < 1e-8
    assert rel(r.m_eff, M_EFF) < 1e-14
    # Energy balance: what the damping took is what the rebound lacks.
    assert rel(r.dissipated_energy, 0.5 * M_EFF * V0**2 * (1 - e**2)) < 1e-7
    # Force reversal: the damped force is attractive near the end of contact.
    assert r.min_force < 0.0 < r.max_force


@pytest.mark.parametrize(
    "law",
    [
        dict(law="linear", k=K_LIN),
        dict(law="hertz", k=K_HERTZ, beta=0.25),
        dict(law="hertz", k=K_HERTZ, beta=0.5),
        dict(law="power", k=K_HERTZ, alpha=1.3, beta=0.1),
    ],
)
@pytest.mark.parametrize("damping", [dict(c=0.0), dict(restitution=1.0)])
def test_undamped_collision_conserves_energy(law, damping):
    r = granflow.collide(v0=V0, **law, **damping, **PAPER)
    assert abs(r.restitution - 1.0) < 1e-9
    assert abs(r.dissipated_energy) < 1e-9 * 0.5 * M_EFF * V0**2
    assert r.law["c"] == 0.0
    # Undamped: the elastic maximum overlap ((alpha+1) m v0^2 / (2K))^(1/(alpha+1)).
    alpha = r.law["alpha"]
    x_max = ((alpha + 1) * M_EFF * V0**2 / (2 * r.law["k"])) ** (1 / (alpha + 1))
    assert rel(r.max_overlap, x_max) < 1e-9


@pytest.mark.parametrize("beta, c", [(0.25, 5.8), (0.25, 21.39), (0.5, 75.26), (0.5, 315.65)])
def test_calibrate_inverts_collide(beta, c):
    e = granflow.collide(law="hertz", k=K_HERTZ, beta=beta, c=c, v0=V0, **PAPER).restitution
    cal = granflow.calibrate(law="hertz", k=K_HERTZ, beta=beta, restitution=e, v0=V0, **PAPER)
    assert rel(cal.c, c) < 1e-6
    assert cal.method == "root_finding" and cal.collisions > 0
    assert abs(cal.achieved - e) < 1e-9
    assert cal.law["c"] == cal.c and cal.law["beta"] == beta


# Table 1 of the paper (C in its units). The beta = 1/4, e = 0.6 cell computes
# to 5.8066; the paper prints 5.80.
TABLE_1 = [
    # e, linear, beta = 1/4
    (1.0, 0.0, 0.0),
    (0.6, 0.52, 5.80),
    (0.4, 0.91, 10.13),
    (0.1, 1.91, 21.39),
]


@pytest.mark.parametrize("e, c_linear, c_quarter", TABLE_1)
def test_table_1_linear_and_quarter_columns(e, c_linear, c_quarter):
    lin = granflow.calibrate(law="linear", k=K_LIN, restitution=e, **PAPER)
    assert abs(lin.c - c_linear) <= 0.01
    assert lin.method == "closed_form" and lin.collisions == 0
    quarter = granflow.calibrate(law="hertz", k=K_HERTZ, beta=0.25, restitution=e, **PAPER)
    assert abs(quarter.c - c_quarter) <= 0.01
    for cal in (lin, quarter):
        assert abs(cal.achieved - e) < 1e-8
        assert cal.target == e and cal.v0 == 0.6
        assert cal.velocity_independent


def test_quarter_cell_computes_to_5_8066():
    cal = granflow.calibrate(law="hertz", k=K_HERTZ, beta=0.25, restitution=0.6, **PAPER)
    assert abs(cal.c - 5.8066) < 5e-4


def test_linear_closed_form_agrees_with_the_helper():
    cal = granflow.calibrate(law="linear", k=K_LIN, restitution=0.6, **PAPER)
    assert rel(cal.c, granflow.linear_damping(0.6, M_EFF, K_LIN)) < 1e-14
    zeta = -math.log(0.6) / math.sqrt(math.pi**2 + math.log(0.6) ** 2)
    assert rel(cal.c, 2 * zeta * math.sqrt(M_EFF * K_LIN)) < 1e-12


def test_restitution_is_velocity_independent_only_where_eq6_says():
    def e_at(v0, beta, c):
        return granflow.collide(law="hertz", k=K_HERTZ, beta=beta, c=c, v0=v0, **PAPER).restitution

    # Eq. 6: beta = 1/4 with alpha = 3/2 makes e independent of v0.
    assert abs(e_at(0.1, 0.25, 5.8) - e_at(2.0, 0.25, 5.8)) < 1e-8
    # beta = 1/2: e falls with the impact velocity.
    assert e_at(0.1, 0.5, 75.26) > e_at(0.6, 0.5, 75.26) + 0.05 > e_at(2.0, 0.5, 75.26) + 0.1


def test_collide_with_restitution_calibrates_at_v0():
    r = granflow.collide(law="hertz", k=K_HERTZ, beta=0.5, restitution=0.6, v0=V0, **PAPER)
    assert abs(r.restitution - 0.6) < 1e-8
    assert r.calibrated_c is not None and r.calibrated_c == r.law["c"]
    assert abs(r.calibrated_c - 75.26) / 75.26 < 0.02  # the paper's column is ~1% off
    assert granflow.collide(law="linear", k=K_LIN, c=0.52, v0=V0, **PAPER).calibrated_c is None


def test_clamped_tension_never_attracts_and_rebounds_faster():
    allowed = granflow.collide(law="linear", k=K_LIN, c=0.52, v0=V0, **PAPER)
    clamped = granflow.collide(
        law="linear", k=K_LIN, c=0.52, v0=V0, tension="clamped", record=True, **PAPER
    )
    assert clamped.law["tension"] == "clamped" and allowed.law["tension"] == "allowed"
    assert clamped.min_force >= 0.0
    assert np.all(clamped.force >= 0.0)
    # No attractive tail: the grains leave faster, and sooner (force reaches 0 first).
    assert clamped.restitution > allowed.restitution
    assert clamped.contact_time < allowed.contact_time


def test_recorded_series_are_float64_arrays_of_one_length():
    r = granflow.collide(law="linear", k=K_LIN, c=0.52, v0=V0, record=True, **PAPER)
    arrays = [r.time, r.overlap, r.force, r.velocity]
    for a in arrays:
        assert isinstance(a, np.ndarray) and a.dtype == np.float64 and a.ndim == 1
    assert len({len(a) for a in arrays}) == 1 and len(r.time) > 10
    assert r.time[0] == 0.0 and r.overlap[0] == 0.0 and r.velocity[0] == V0
    assert np.all(np.diff(r.time) > 0.0)
    assert np.all(r.overlap >= 0.0)
    assert abs(r.velocity[-1] - (-r.restitution * V0)) < 1e-12 * V0
    assert abs(r.time[-1] - r.contact_time) < 1e-15
    assert r.overlap.max() == pytest.approx(r.max_overlap, rel=1e-12)
    # Fig. 1: the force follows F = K x + C xdot (tension allowed).
    assert np.allclose(r.force, K_LIN * r.overlap + 0.52 * r.velocity, rtol=1e-12, atol=1e-12)
    # Results are read-only views of the collision.
    with pytest.raises(ValueError):
        r.overlap[0] = 1.0
    # Not recorded: no arrays.
    plain = granflow.collide(law="linear", k=K_LIN, c=0.52, v0=V0, **PAPER)
    assert plain.time is None and plain.force is None


# The bulk engine's velocity-Verlet step evaluates the damping with the
# half-step velocity, which makes it first order in dt for a damped contact:
# the linear law at dt = t_c/50 gives e 0.8% low, the error halving with dt. That is the DEM step's real cost in accuracy, shown
# in docs/collision-speed-vs-error.md; these tests pin its size and order.
@pytest.mark.parametrize(
    "law",
    [
        dict(law="linear", k=K_LIN, c=0.52),
        dict(law="hertz", k=K_HERTZ, beta=0.25, c=5.8),
        dict(law="hertz", k=K_HERTZ, beta=0.5, c=75.26),
    ],
)
def test_fixed_step_at_50_steps_per_contact_is_within_two_percent(law):
    adaptive = granflow.collide(v0=V0, **law, **PAPER)
    fixed = granflow.collide(v0=V0, method="fixed", steps_per_contact=50, **law, **PAPER)
    assert fixed.method == "fixed" and adaptive.method == "adaptive"
    assert adaptive.dt is None
    assert rel(fixed.dt, adaptive.contact_time / 50) < 1e-12
    assert rel(fixed.restitution, adaptive.restitution) < 0.02
    assert 45 <= fixed.steps <= 55
    # The same dt given directly gives the same collision.
    again = granflow.collide(v0=V0, method="fixed", dt=fixed.dt, **law, **PAPER)
    assert again.restitution == fixed.restitution and again.steps == fixed.steps


def test_fixed_step_error_falls_with_the_time_step():
    exact, _ = linear_analytic(0.52)
    errors = [
        abs(
            granflow.collide(
                law="linear", k=K_LIN, c=0.52, v0=V0, method="fixed", steps_per_contact=n, **PAPER
            ).restitution
            - exact
        )
        for n in (25, 100, 400)
    ]
    assert errors[0] > errors[1] > errors[2]
    # The linear law at 400 steps per contact is within 0.2% (first order, see above).
    assert errors[2] / exact < 0.002


def test_overdamped_contact_does_not_rebound():
    r = granflow.collide(law="linear", k=K_LIN, c=100.0, v0=V0, **PAPER)
    assert r.outcome == "no_rebound" and not r.rebounded
    assert r.restitution == 0.0
    assert r.contact_time is None
    assert r.to_dict()["contact_time"] is None
    # Nearly all the impact energy is gone.
    assert rel(r.dissipated_energy, 0.5 * M_EFF * V0**2) < 1e-9
    with pytest.raises(granflow.UnreachableError, match="never separate"):
        granflow.contact_time(law="linear", k=K_LIN, c=100.0, v0=V0, **PAPER)
    with pytest.raises(ValueError, match="never separate"):
        granflow.collide(
            law="linear", k=K_LIN, c=100.0, v0=V0, method="fixed", steps_per_contact=50, **PAPER
        )


def test_ice_from_material_data_follows_the_ramirez_series_at_low_speed():
    # Fig. 2: ice, E = 9.1 GPa, nu = 0.28, rho = 920, D = 1 cm, A = 2.35e-5 s.
    ice = dict(law="hertz", beta=0.5, young=9.1e9, poisson=0.28, diameter=0.01, density=920.0)
    k = granflow.hertz_stiffness(9.1e9, 0.28, 0.0025)
    assert rel(k, math.sqrt(2) / 3 * 9.1e9 * math.sqrt(0.005) / (1 - 0.28**2)) < 1e-12
    m_eff = granflow.sphere_mass(0.01, 920.0) / 2
    v_star = granflow.ramirez_v_star(2.35e-5, k, m_eff)
    v = 1e-5 * v_star
    r = granflow.collide(a=2.35e-5, v0=v, **ice)
    assert rel(r.law["k"], k) < 1e-12 and rel(r.law["c"], 1.5 * 2.35e-5 * k) < 1e-12
    assert abs(r.restitution - granflow.ramirez_series(v, v_star)) < 1e-3


def test_contact_time_helper_matches_collide():
    tc = granflow.contact_time(law="linear", k=K_LIN, c=0.52, v0=V0, **PAPER)
    assert rel(tc, linear_analytic(0.52)[1]) < 1e-8
    r = granflow.collide(law="hertz", k=K_HERTZ, beta=0.25, c=5.8, v0=V0, **PAPER)
    assert granflow.contact_time(law="hertz", k=K_HERTZ, beta=0.25, c=5.8, v0=V0, **PAPER) == r.contact_time


def test_closed_form_helpers():
    assert rel(granflow.sphere_mass(0.01, 1000.0), 1000 * math.pi * 1e-6 / 6) < 1e-14
    # T_R = pi R / (0.16 nu + 0.88) sqrt(rho / G), G = E / (2 (1 + nu)): 8.641 us for ice.
    g = 9.1e9 / (2 * 1.28)
    t_r = math.pi * 0.005 / (0.16 * 0.28 + 0.88) * math.sqrt(920.0 / g)
    assert rel(granflow.rayleigh_time(0.005, 920.0, 9.1e9, 0.28), t_r) < 1e-14
    assert abs(t_r - 8.641e-6) < 1e-9
    assert granflow.bridges_ice(1.0) == pytest.approx(0.32, rel=1e-15)
    assert granflow.bridges_ice(10.0) == pytest.approx(0.32 * 10**-0.234, rel=1e-14)
    assert granflow.ramirez_series(0.0, 1.0) == 1.0
    assert rel(granflow.linear_damping(0.6, M_EFF, K_LIN), 0.519362) < 1e-5
    assert isinstance(granflow.__version__, str) and granflow.__version__


def test_collisions_run_in_parallel_threads_with_identical_results():
    expected = granflow.calibrate(law="hertz", k=K_HERTZ, beta=0.5, restitution=0.4, **PAPER).c
    results = []

    def work():
        results.append(
            granflow.calibrate(law="hertz", k=K_HERTZ, beta=0.5, restitution=0.4, **PAPER).c
        )

    threads = [threading.Thread(target=work) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results == [expected] * 4


# --- result objects ----------------------------------------------------------

COLLIDE_JSON_KEYS = {
    "restitution", "contact_time", "max_overlap", "max_force", "min_force",
    "dissipated_energy", "outcome", "steps", "force_evaluations", "v0", "m_eff",
    "method", "dt", "law", "calibrated_c",
}
CALIBRATE_JSON_KEYS = {
    "c", "target", "achieved", "v0", "method", "collisions", "velocity_independent",
    "m_eff", "law",
}
LAW_KEYS = {"name", "k", "c", "alpha", "beta", "tension"}


def test_to_dict_has_the_cli_json_keys_and_is_json():
    r = granflow.collide(law="hertz", k=K_HERTZ, beta=0.25, c=5.8, v0=V0, record=True, **PAPER)
    d = r.to_dict()
    assert set(d) == COLLIDE_JSON_KEYS and set(d["law"]) == LAW_KEYS
    assert d["law"] == {"name": "hertz", "k": 1e6, "c": 5.8, "alpha": 1.5, "beta": 0.25,
                        "tension": "allowed"}
    assert d["restitution"] == r.restitution and d["steps"] == r.steps and d["outcome"] == "rebound"
    assert json.loads(json.dumps(d, allow_nan=False)) == d
    cal = granflow.calibrate(law="hertz", k=K_HERTZ, beta=0.25, restitution=0.6, **PAPER)
    c = cal.to_dict()
    assert set(c) == CALIBRATE_JSON_KEYS and set(c["law"]) == LAW_KEYS
    assert c["c"] == cal.c and c["law"]["c"] == cal.c and c["method"] == "root_finding"
    assert json.loads(json.dumps(c, allow_nan=False)) == c


def test_reprs_are_informative():
    r = granflow.collide(law="linear", k=K_LIN, c=0.52, v0=V0, **PAPER)
    text = repr(r)
    assert text.startswith("CollisionResult(") and "outcome='rebound'" in text
    assert "restitution=0.599614" in text and "linear" in text
    cal = granflow.calibrate(law="linear", k=K_LIN, restitution=0.6, **PAPER)
    assert repr(cal).startswith("Calibration(c=0.5193") and "closed_form" in repr(cal)


# --- bad input ---------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(law="linear", k=-1, diameter=0.01, density=1000, v0=0.6),
         "invalid value -1 for `k`: expected a finite number > 0"),
        (dict(law="spring", k=1e4, diameter=0.01, density=1000, v0=0.6),
         "invalid value spring for `law`: expected one of linear, hertz, power"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, tension="sometimes"),
         "invalid value sometimes for `tension`: expected one of allowed, clamped"),
        (dict(law="linear", k=1e4, diameter=0.01, v0=0.6),
         "missing `density`: expected a density (kg/m^3) > 0 with diameter"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, method="fixed"),
         'missing `dt`: expected a time step dt (s) or steps_per_contact for method = "fixed"'),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, method="fixed",
              dt=1e-6, steps_per_contact=50),
         "conflicting `dt`: give either dt or steps_per_contact, not both"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, dt=1e-6),
         'invalid value 0.000001 for `dt`: expected nothing unless method = "fixed"'),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, method="euler"),
         "invalid value euler for `method`: expected one of adaptive, fixed"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=-0.6),
         "invalid value -0.6 for `v0`: expected a finite number > 0"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=float("nan")),
         "invalid value NaN for `v0`: expected a finite number > 0"),
        (dict(law="hertz", k=1e6, diameter=0.01, density=1000, v0=0.6), "...`beta`"),
        (dict(law="linear", k=1e4, c=0.5, restitution=0.6, diameter=0.01, density=1000, v0=0.6),
         "conflicting `c`: give at most one of c, a, restitution"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, rtol=0.0),
         "invalid value 0 for `rtol`: expected a tolerance in [1e-14, 1e-3]"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, method="fixed", dt=1.0),
         "invalid value 1 for `dt`: expected a time step below half the undamped contact time"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, method="fixed",
              steps_per_contact=1),
         "invalid value 1 for `steps_per_contact`: expected a number of steps >= 2"),
        (dict(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, method="fixed",
              dt=1e-10, record=True), "...recorded steps when record = True"),
    ],
)
def test_bad_collide_input_raises_value_error_naming_it(kwargs, message):
    with pytest.raises(ValueError) as info:
        granflow.collide(**kwargs)
    assert isinstance(info.value, granflow.ParameterError)
    assert isinstance(info.value, granflow.GranflowError)
    if message.startswith("..."):
        assert message[3:] in str(info.value)
    else:
        assert str(info.value) == message


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(restitution=1.5, law="linear", k=1e4, diameter=0.01, density=1000),
         "invalid value 1.5 for `restitution`: expected a restitution in (0, 1]"),
        (dict(restitution=0.0, law="hertz", k=1e6, beta=0.25, diameter=0.01, density=1000),
         "invalid value 0 for `restitution`: expected a restitution in (0, 1]"),
        (dict(restitution=0.6, law="hertz", k=1e6, beta=0.25, diameter=0.01, density=1000,
              tension="never"),
         "invalid value never for `tension`: expected one of allowed, clamped"),
        (dict(restitution=0.6, law="linear", k=1e4, diameter=0.01, density=1000, v0=0.0),
         "invalid value 0 for `v0`: expected a finite number > 0"),
    ],
)
def test_bad_calibrate_input_raises_value_error(kwargs, message):
    with pytest.raises(granflow.ParameterError) as info:
        granflow.calibrate(**kwargs)
    assert str(info.value) == message


def test_wrong_types_and_unknown_keywords_raise_type_error():
    with pytest.raises(TypeError):
        granflow.collide(law="linear", k="stiff", diameter=0.01, density=1000, v0=0.6)
    with pytest.raises(TypeError):
        granflow.collide(law="linear", k=1e4, diameter=0.01, density=1000, v0=0.6, stiffness=1)
    with pytest.raises(TypeError):
        granflow.collide(law="linear", k=1e4, diameter=0.01, density=1000)  # no v0
    with pytest.raises(TypeError):
        granflow.collide("linear", k=1e4, diameter=0.01, density=1000, v0=0.6)  # keyword-only


@pytest.mark.parametrize(
    "call",
    [
        lambda: granflow.sphere_mass(-0.01, 1000.0),
        lambda: granflow.hertz_stiffness(9.1e9, 0.5, 0.0025),
        lambda: granflow.rayleigh_time(0.005, 920.0, float("inf"), 0.28),
        lambda: granflow.linear_damping(0.0, M_EFF, K_LIN),
        lambda: granflow.ramirez_v_star(2.35e-5, 0.0, M_EFF),
        lambda: granflow.ramirez_series(-1.0, 1.0),
        lambda: granflow.bridges_ice(0.0),
    ],
)
def test_helpers_reject_meaningless_input(call):
    with pytest.raises(ValueError):
        call()


def test_fixed_step_error_of_the_linear_law_is_first_order():
    law = dict(law="linear", k=K_LIN, c=0.52)
    exact = granflow.collide(v0=V0, **law, **PAPER).restitution

    def err(n):
        return granflow.collide(v0=V0, method="fixed", steps_per_contact=n, **law, **PAPER).restitution - exact

    e100, e200, e400 = abs(err(100)), abs(err(200)), abs(err(400))
    assert 0 < e400 < e200 < e100
    assert 1.6 < e100 / e200 < 2.4
