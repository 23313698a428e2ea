"""Tests of granflow.Simulation (the sheared box from a case) and granflow.read_run.

Tiny boxes (4-5 mean diameters, 60-120 grains) at the paper's linear law
(K = 1e4 N/m, e = 0.6), phi = 0.5 and S = 0.1, where one unit of strain is
about 300 steps of dt = t_c / 50.
"""

import copy
import json
import os
import signal
import threading
import time

import numpy as np
import pytest

import granflow
from granflow.output import SERIES_KEYS

CASE = {
    "name": "tiny",
    "particles": {
        "diameter": {"distribution": "uniform", "min": 0.009, "max": 0.011},
        "density": 1000.0,
    },
    "contact": {"law": "linear", "k": 1.0e4, "restitution": 0.6},
    "box": {"size_in_diameters": [4, 4, 4]},
    "flow": {"kind": "simple_shear", "solid_fraction": 0.5, "shear_rate": 0.1},
    "run": {"strain": 0.3, "dt": {"contact_time_fraction": 50}, "seed": 3},
}

# The same case as TOML text (line 13 holds flow.solid_fraction).
CASE_TOML = """\
name = "tiny"
[particles]
diameter = { distribution = "uniform", min = 0.009, max = 0.011 }
density = 1000.0
[contact]
law = "linear"
k = 1.0e4
restitution = 0.6
[box]
size_in_diameters = [4, 4, 4]
[flow]
kind = "simple_shear"
solid_fraction = 0.5
shear_rate = 0.1
[run]
strain = 0.3
dt = { contact_time_fraction = 50 }
seed = 3
"""

SUMMARY_KEYS = {
    # DESIGN.md 2.4: measurements ...
    *(f"tau_{c}{p}" for c in ("xx", "yy", "zz", "xy") for p in ("", "_kinetic", "_contact")),
    "coordination",
    "contact_duration_s",
    "contact_duration_over_tc",
    "inertial_number",
    "bulk_friction",
    "mean_overlap_over_d",
    "max_overlap_over_d",
    # ... inputs ...
    "solid_fraction",
    "shear_rate",
    "law",
    "dt",
    "n_particles",
    "seed",
    # ... and cost.
    "steps",
    "wall_seconds",
    "particle_steps_per_second",
    "threads",
}


def case(**changes):
    """CASE with `table.key=value` changes, e.g. case(**{"box.size_in_diameters": [5, 5, 5]})."""
    c = copy.deepcopy(CASE)
    for dotted, value in changes.items():
        *parents, last = dotted.split(".")
        t = c
        for p in parents:
            t = t[p]
        t[last] = value
    return c


def bits(a):
    return np.ascontiguousarray(a).view(np.uint64)


@pytest.fixture
def case_file(tmp_path):
    p = tmp_path / "tiny.toml"
    p.write_text(CASE_TOML)
    return p


# --- construction ------------------------------------------------------------


def test_dict_toml_and_file_give_the_same_state(case_file):
    sims = [
        granflow.Simulation.from_dict(CASE),
        granflow.Simulation.from_toml(CASE_TOML),
        granflow.Simulation.from_file(case_file),
        granflow.Simulation.from_file(str(case_file)),
        granflow.Simulation(CASE),
        granflow.Simulation(CASE_TOML),
        granflow.Simulation(case_file),
    ]
    ref = sims[0]
    assert ref.n_particles > 30
    for s in sims[1:]:
        assert s.n_particles == ref.n_particles
        assert np.array_equal(bits(s.positions), bits(ref.positions))
        assert np.array_equal(bits(s.velocities), bits(ref.velocities))
        assert np.array_equal(bits(s.radii), bits(ref.radii))
    assert [s.source for s in sims[:3]] == ["<dict>", "<string>", str(case_file)]
    assert ref.name == "tiny"


def test_overrides_as_dict_or_strings_match_an_edited_case(case_file):
    edited = granflow.Simulation.from_dict(case(**{"flow.solid_fraction": 0.45, "run.seed": 9}))
    by_dict = granflow.Simulation.from_file(
        case_file, set={"flow.solid_fraction": 0.45, "run.seed": 9}
    )
    by_list = granflow.Simulation.from_toml(
        CASE_TOML, set=["flow.solid_fraction=0.45", "run.seed=9"]
    )
    for s in (by_dict, by_list):
        assert s.n_particles == edited.n_particles
        assert np.array_equal(bits(s.positions), bits(edited.positions))
        assert "solid_fraction = 0.45" in s.case_toml
    assert by_dict.summary()["solid_fraction"] == 0.45
    # A str value is a TOML string; the effective text reloads to the same case.
    hertz = granflow.Simulation(
        CASE, set={"contact.law": "hertz", "contact.k": 1e6, "contact.beta": 0.25}
    )
    assert hertz.summary()["law"]["name"] == "hertz"
    again = granflow.Simulation.from_toml(hertz.case_toml)
    assert np.array_equal(bits(again.positions), bits(hertz.positions))


def test_numpy_values_are_accepted_in_a_dict():
    s = granflow.Simulation(
        case(**{"box.size_in_diameters": np.array([4, 4, 4]), "flow.solid_fraction": np.float64(0.5)})
    )
    assert s.n_particles == granflow.Simulation(CASE).n_particles


# --- state ---------------------------------------------------------------------


def test_step_advances_steps_and_time_by_n_dt():
    s = granflow.Simulation(CASE)
    assert (s.steps, s.time, s.strain) == (0, 0.0, 0.0)
    s.step(37)
    assert s.steps == 37
    assert s.time == pytest.approx(37 * s.dt, rel=1e-12)
    s.step(0)
    s.step(13)
    assert s.steps == 50
    assert s.time == pytest.approx(50 * s.dt, rel=1e-12)
    assert s.strain == pytest.approx(s.shear_rate_per_s * s.time, rel=1e-12)
    p = s.parameters
    assert p["dt"] == s.dt and p["n_particles"] == s.n_particles
    # dt = t_c / 50 of the linear law for the mean pair.
    assert s.dt == pytest.approx(p["contact_time_linear"] / 50, rel=1e-12)


def test_arrays_have_the_documented_shapes_and_are_copies():
    s = granflow.Simulation(CASE)
    n = s.n_particles
    assert s.positions.shape == (n, 3) and s.positions.dtype == np.float64
    assert s.velocities.shape == (n, 3)
    assert s.radii.shape == (n,) and s.masses.shape == (n,)
    np.testing.assert_allclose(s.masses, 1000.0 * 4.0 / 3.0 * np.pi * s.radii**3, rtol=1e-12)
    a = s.positions
    a[:] = 0.0
    assert np.any(s.positions != 0.0)


def test_positions_stay_in_the_box_and_radii_in_the_distribution():
    s = granflow.Simulation(CASE)
    s.run(0.3)
    lx, ly, lz = s.parameters["box_length"]
    r = s.positions
    assert np.all(r >= 0.0)
    assert np.all(r[:, 0] < lx) and np.all(r[:, 1] < ly) and np.all(r[:, 2] < lz)
    # Diameters are drawn from [0.009, 0.011] m, then scaled together to hit phi.
    scale = s.summary()["packing"]["diameter_scale"]
    assert abs(scale - 1.0) < 0.05
    d = 2.0 * s.radii
    assert d.min() >= 0.009 * scale * (1 - 1e-12)
    assert d.max() <= 0.011 * scale * (1 + 1e-12)
    assert d.std() > 0.0003  # not monodisperse
    phi = np.sum(np.pi / 6.0 * d**3) / s.parameters["volume"]
    assert phi == pytest.approx(0.5, rel=1e-9)


def peculiar_momentum(s):
    ly = s.parameters["box_length"][1]
    u = s.velocities.copy()
    u[:, 0] -= s.shear_rate_per_s * (s.positions[:, 1] - ly / 2)
    m = s.masses[:, None]
    return np.sum(m * u, axis=0), np.sum(m * np.abs(u), axis=0)


def test_peculiar_momentum_is_zero():
    s = granflow.Simulation(CASE)
    for _ in range(3):
        total, scale = peculiar_momentum(s)
        assert np.all(np.abs(total) <= 1e-9 * scale.max()), (total, scale)
        s.step(60)


def test_contacts_are_touching_pairs():
    s = granflow.Simulation(CASE)
    s.run(0.3)
    c = s.contacts
    m = len(c["i"])
    assert m > 0
    assert c["i"].dtype == np.int64 and c["j"].dtype == np.int64
    assert np.all(c["i"] < c["j"]) and np.all(c["j"] < s.n_particles)
    assert c["overlap"].shape == (m,) and c["branch"].shape == (m, 3) and c["force"].shape == (m, 3)
    assert np.all(c["overlap"] > 0)
    dist = np.linalg.norm(c["branch"], axis=1)
    np.testing.assert_allclose(dist, s.radii[c["i"]] + s.radii[c["j"]] - c["overlap"], rtol=1e-10)
    # Normal forces only (friction 0): parallel to the branch vector.
    cross = np.cross(c["branch"], c["force"])
    assert np.all(np.linalg.norm(cross, axis=1) <= 1e-9 * dist * np.linalg.norm(c["force"], axis=1) + 1e-30)


# --- measurements ----------------------------------------------------------------


def test_summary_has_the_fields_of_summary_json():
    s = granflow.Simulation(CASE)
    s.run()
    summary = s.summary()
    assert SUMMARY_KEYS <= set(summary)
    assert set(summary["tau_xy"]) == {"mean", "std_err"}
    assert summary["n_particles"] == s.n_particles
    assert summary["steps"] == s.steps
    assert summary["seed"] == 3
    assert summary["strain"] == pytest.approx(s.strain)
    assert summary["strain"] >= 0.3
    assert summary["law"]["name"] == "linear" and summary["law"]["k"] == 1e4
    json.dumps(summary)  # JSON-able


def test_series_have_equal_lengths_and_finite_stresses():
    s = granflow.Simulation(CASE)
    s.run()
    series = s.series()
    assert tuple(series) == SERIES_KEYS
    n = len(series["step"])
    assert n >= 10
    assert all(v.shape == (n,) for v in series.values())
    assert series["step"].dtype == np.int64 and series["contacts"].dtype == np.float64
    assert np.all(np.diff(series["step"]) > 0)
    for k in SERIES_KEYS:
        if k.startswith("tau_"):
            assert np.all(np.isfinite(series[k])), k
    for c in ("xx", "yy", "zz", "xy"):
        np.testing.assert_allclose(
            series[f"tau_{c}"],
            series[f"tau_{c}_kinetic"] + series[f"tau_{c}_contact"],
            rtol=1e-12,
            atol=1e-15,
        )
    np.testing.assert_allclose(series["time"], series["step"] * s.dt, rtol=1e-12)
    np.testing.assert_allclose(
        series["coordination"], 2.0 * series["contacts"] / s.n_particles, rtol=1e-12
    )


def test_shear_stress_is_positive_and_the_summary_agrees_with_the_series():
    s = granflow.Simulation(case(**{"box.size_in_diameters": [5, 5, 5]}))
    # 300 samples: enough correlation times for a meaningful error bar (30
    # samples of a 0.3 strain run give an error as large as the mean).
    s.run(3.0)
    series = s.series()
    summary = s.summary()
    assert series["tau_xy"][-10:].mean() > 0.0
    assert summary["tau_xy"]["mean"] > 3 * summary["tau_xy"]["std_err"] > 0.0
    assert summary["tau_yy"]["mean"] > 0.0  # compression positive
    # The summary averages the steady part of this very series.
    start = len(series["tau_xy"]) - summary["steady_samples"]
    assert summary["tau_xy"]["mean"] == pytest.approx(series["tau_xy"][start:].mean(), rel=1e-9)


def test_two_identical_simulations_are_bit_identical():
    a, b = granflow.Simulation(CASE), granflow.Simulation(CASE)
    a.step(200)
    b.step(120)
    b.step(80)
    assert np.array_equal(bits(a.positions), bits(b.positions))
    assert np.array_equal(bits(a.velocities), bits(b.velocities))
    c = granflow.Simulation(case(**{"run.seed": 4}))
    c.step(200)
    assert not np.array_equal(bits(a.positions), bits(c.positions))


# --- threads and signals ---------------------------------------------------------


def test_run_releases_the_gil():
    s = granflow.Simulation(case(**{"box.size_in_diameters": [5, 5, 5]}))
    done = threading.Event()
    took = []

    def work():
        t0 = time.perf_counter()
        s.run(strain=20.0)
        took.append(time.perf_counter() - t0)
        done.set()

    worker = threading.Thread(target=work)
    count, last, max_gap = 0, time.perf_counter(), 0.0
    worker.start()
    while not done.is_set():
        count += 1
        now = time.perf_counter()
        max_gap = max(max_gap, now - last)
        last = now
    worker.join()
    assert s.strain >= 20.0
    assert took[0] > 0.05, "run too short to tell"
    # With the GIL held this thread would stall for the whole run.
    assert count > 1000
    assert max_gap < 0.5 * took[0], (max_gap, took[0])


class Interrupted(Exception):
    pass


def test_a_signal_stops_the_run_cleanly():
    s = granflow.Simulation(CASE)

    def handler(signum, frame):
        raise Interrupted()

    old = signal.signal(signal.SIGINT, handler)
    timer = threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT))
    try:
        timer.start()
        t0 = time.perf_counter()
        with pytest.raises(Interrupted):
            s.run(strain=1000.0)
        took = time.perf_counter() - t0
    finally:
        timer.cancel()
        signal.signal(signal.SIGINT, old)
    assert 0.0 < s.strain < 1000.0
    assert took < 5.0
    steps = s.steps
    s.step(5)  # still usable, at a step boundary
    assert s.steps == steps + 5
    assert s.time == pytest.approx(s.steps * s.dt, rel=1e-12)


# --- errors ------------------------------------------------------------------------

SOLID_FRACTION_MESSAGE = "`flow.solid_fraction`: invalid value 0.8: expected a solid fraction in (0, 0.74)"


def test_bad_solid_fraction_is_a_value_error_naming_the_key(case_file):
    with pytest.raises(ValueError) as e:
        granflow.Simulation.from_toml(CASE_TOML.replace("solid_fraction = 0.5", "solid_fraction = 0.8"))
    assert str(e.value) == f"<string>:13:1: {SOLID_FRACTION_MESSAGE}"
    assert isinstance(e.value, granflow.ParameterError)
    assert isinstance(e.value, granflow.GranflowError)
    # A dict has no lines: the message names the key only.
    with pytest.raises(granflow.ParameterError) as e:
        granflow.Simulation.from_dict(case(**{"flow.solid_fraction": 0.8}))
    assert str(e.value) == f"<dict>: {SOLID_FRACTION_MESSAGE}"
    with pytest.raises(ValueError) as e:
        granflow.Simulation.from_file(case_file, set={"flow.solid_fraction": 0.8})
    assert str(e.value) == f"{case_file}:13:1: {SOLID_FRACTION_MESSAGE}"
    with pytest.raises(ValueError, match="invalid value 0.8"):
        granflow.Simulation(case_file, set=["flow.solid_fraction=0.8"])


def test_unknown_keys_are_value_errors():
    with pytest.raises(ValueError) as e:
        granflow.Simulation.from_toml("bogus = 1\n" + CASE_TOML)
    assert str(e.value) == (
        "<string>:1:1: `bogus`: unknown field `bogus`, expected one of "
        "`name`, `particles`, `contact`, `box`, `flow`, `run`, `output`"
    )
    with pytest.raises(ValueError, match="unknown field `foo`, expected one of `strain`, `dt`"):
        granflow.Simulation.from_dict(case(**{"run.foo": 1}))
    with pytest.raises(ValueError) as e:
        granflow.Simulation(CASE, set={"flow.bogus": 1})
    assert str(e.value).startswith("--set: unknown key `flow.bogus` in `flow.bogus=1`; known keys: name, ")


def test_values_without_a_toml_form_are_value_errors():
    with pytest.raises(ValueError) as e:
        granflow.Simulation(case(**{"contact.c": None}))
    assert str(e.value) == "<dict>: `contact.c`: None has no TOML form: leave the key out instead"
    with pytest.raises(ValueError, match="`run.seed`: a value of type object has no TOML form"):
        granflow.Simulation(case(**{"run.seed": object()}))
    with pytest.raises(ValueError, match="expected a dict"):
        granflow.Simulation.from_dict([1, 2])
    with pytest.raises(ValueError, match="expected a path, a TOML string or a dict"):
        granflow.Simulation(42)
    with pytest.raises(ValueError, match="TOML syntax error"):
        granflow.Simulation.from_toml("name = \n[")
    with pytest.raises(ValueError, match=r"invalid value: integer `-1`, expected u64"):
        granflow.Simulation(CASE, set=["run.seed=-1"])


def test_a_box_too_large_to_allocate_is_a_value_error():
    # ~1e9 grains: must be refused before allocating (the OOM killer would end the interpreter).
    with pytest.raises(ValueError) as e:
        granflow.Simulation(case(**{"box.size_in_diameters": [1000, 1000, 1000]}))
    assert str(e.value).startswith(
        "<dict>: `box.size_in_diameters`: the box holds 945474909 particles at this solid fraction; "
        "at most 10000000"
    )


def test_a_missing_file_is_file_not_found(tmp_path):
    missing = tmp_path / "nope.toml"
    with pytest.raises(FileNotFoundError) as e:
        granflow.Simulation.from_file(missing)
    assert e.value.filename == str(missing)
    with pytest.raises(FileNotFoundError):
        granflow.Simulation(str(missing))
    with pytest.raises(IsADirectoryError):
        granflow.Simulation.from_file(tmp_path)


def test_bad_step_and_strain_arguments_are_value_errors():
    s = granflow.Simulation(CASE)
    with pytest.raises(ValueError, match="`n`"):
        s.step(-1)
    with pytest.raises(ValueError, match="invalid value -1 for `strain`"):
        s.run(-1.0)
    with pytest.raises(ValueError, match="`strain`"):
        s.run(float("nan"))
    s.run(0.0)
    assert s.steps == 0


def test_a_blow_up_is_a_no_convergence_error():
    s = granflow.Simulation(case(**{"flow.solid_fraction": 0.65, "flow.shear_rate": 10.0}))
    with pytest.raises(granflow.NoConvergenceError, match="overlap") as e:
        s.run(2.0)
    assert isinstance(e.value, RuntimeError)


def test_repr_names_the_case():
    s = granflow.Simulation(CASE)
    assert repr(s).startswith("Simulation(name='tiny', n_particles=")


# --- read_run ----------------------------------------------------------------------


def write_run(directory, n_samples=7, n_particles=5, n_snapshots=2):
    """A run directory in the documented layout (DESIGN.md 2.4, granflow.output)."""
    h5py = pytest.importorskip("h5py")
    directory.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    summary = {"tau_xy": {"mean": 1.5, "std_err": 0.1}, "n_particles": n_particles, "steps": 60}
    series = {}
    with h5py.File(directory / "run.h5", "w") as f:
        f.attrs["format_version"] = 1
        f.attrs["granflow_version"] = "0.1.0"
        f.attrs["case_name"] = "tiny"
        f.attrs["case_toml"] = CASE_TOML
        f.attrs["source"] = "tiny.toml"
        f.attrs["summary_json"] = json.dumps(summary)
        g = f.create_group("series")
        for k in SERIES_KEYS:
            if k == "step":
                v = np.arange(n_samples, dtype=np.uint64) * 10
            else:
                v = rng.normal(size=n_samples)
            series[k] = v
            g.create_dataset(k, data=v)
        snaps = f.create_group("snapshots")
        for i in range(n_snapshots):
            s = snaps.create_group(f"{i:04d}")
            s.attrs["step"] = 30 * i
            s.attrs["time"] = 1e-5 * 30 * i
            s.attrs["strain"] = 0.01 * i
            s.attrs["offset"] = 0.001 * i
            s.create_dataset("position", data=rng.uniform(size=(n_particles, 3)))
            s.create_dataset("velocity", data=rng.normal(size=(n_particles, 3)))
            s.create_dataset("radius", data=np.full(n_particles, 0.005))
    (directory / "summary.json").write_text(json.dumps(summary))
    return summary, series


def test_read_run_reads_the_documented_layout(tmp_path):
    summary, series = write_run(tmp_path / "out")
    for path in (tmp_path / "out", str(tmp_path / "out"), tmp_path / "out" / "run.h5"):
        run = granflow.read_run(path)
        assert run.summary == summary
        assert tuple(run.series) == SERIES_KEYS
        for k in SERIES_KEYS:
            np.testing.assert_array_equal(run.series[k], series[k])
        assert run.case_toml == CASE_TOML
        assert run.attrs["format_version"] == 1
        assert run.attrs["case_name"] == run.name == "tiny"
        assert run.attrs["granflow_version"] == "0.1.0"
        assert [s["step"] for s in run.snapshots] == [0, 30]
        snap = run.snapshots[1]
        assert snap["strain"] == pytest.approx(0.01) and snap["offset"] == pytest.approx(0.001)
        assert snap["time"] == pytest.approx(3e-4)
        assert snap["position"].shape == (5, 3) and snap["velocity"].shape == (5, 3)
        assert snap["radius"].shape == (5,)
    # The case stored in the file rebuilds the simulation.
    sim = granflow.Simulation.from_toml(run.case_toml)
    assert sim.name == "tiny"


def test_read_run_falls_back_to_the_summary_attribute_and_checks_the_version(tmp_path):
    h5py = pytest.importorskip("h5py")
    summary, _ = write_run(tmp_path / "a")
    (tmp_path / "a" / "summary.json").unlink()
    assert granflow.read_run(tmp_path / "a").summary == summary
    with h5py.File(tmp_path / "a" / "run.h5", "a") as f:
        f.attrs["format_version"] = 2
    with pytest.raises(ValueError, match="format_version 2"):
        granflow.read_run(tmp_path / "a")
    with pytest.raises(FileNotFoundError):
        granflow.read_run(tmp_path / "missing")
    # A truncated file (a copy cut in half) is named, not an h5py traceback.
    data = (tmp_path / "a" / "run.h5").read_bytes()
    (tmp_path / "a" / "run.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"run\.h5: not a readable HDF5 file \(truncated or corrupted\?\)"):
        granflow.read_run(tmp_path / "a")


def test_simulation_series_and_the_file_share_names():
    s = granflow.Simulation(CASE)
    s.step(10)
    assert tuple(s.series()) == SERIES_KEYS


# --- checkpoints -------------------------------------------------------------


def physics(summary):
    return {k: v for k, v in summary.items() if k not in ("wall_seconds", "particle_steps_per_second", "threads")}


def test_a_resumed_simulation_continues_to_the_bit(tmp_path):
    ref = granflow.Simulation(CASE)
    ref.step(400)
    a = granflow.Simulation(CASE)
    a.step(150)
    path = tmp_path / "state.gfck"
    a.save_checkpoint(path)
    assert not (tmp_path / "state.gfck.partial").exists()
    b = granflow.Simulation.resume(path, CASE)
    assert b.steps == 150
    assert bits(b.positions).tolist() == bits(a.positions).tolist()
    b.step(250)
    assert bits(b.positions).tolist() == bits(ref.positions).tolist()
    assert bits(b.velocities).tolist() == bits(ref.velocities).tolist()
    assert physics(b.summary()) == physics(ref.summary())
    for k, v in ref.series().items():
        assert bits(b.series()[k]).tolist() == bits(v).tolist(), k


def test_bad_checkpoints_raise_value_error_naming_the_file(tmp_path):
    a = granflow.Simulation(CASE)
    a.step(20)
    path = tmp_path / "state.gfck"
    a.save_checkpoint(path)
    good = path.read_bytes()
    path.write_bytes(good[: len(good) // 2])
    with pytest.raises(ValueError, match=r"^cannot resume from .*state\.gfck: bad checkpoint: truncated: "):
        granflow.Simulation.resume(path, CASE)
    path.write_bytes(good)
    with pytest.raises(
        granflow.ParameterError,
        match=r"written for a different case \(solid_fraction: 0\.5 in the checkpoint, solid_fraction: 0\.45 now\)",
    ):
        granflow.Simulation.resume(path, case(**{"flow.solid_fraction": 0.45}))
    with pytest.raises(FileNotFoundError):
        granflow.Simulation.resume(tmp_path / "missing.gfck", CASE)


def test_cli_checkpoints_resume_in_python(tmp_path, case_file):
    """A checkpoint of `granflow run` (SIGTERM) opens in Python with its case."""
    import subprocess
    import shutil

    exe = shutil.which("granflow") or os.path.join(os.path.dirname(__file__), "../../target/release/granflow")
    assert os.path.exists(exe), "build the CLI first: cargo build --release -p granflow-cli"
    out = tmp_path / "run"
    p = subprocess.Popen(
        [exe, "run", str(case_file), "--out", str(out), "--quiet", "--set", "run.strain=100000"],
        stderr=subprocess.PIPE,
    )
    t0 = time.time()
    while not (out / "run.h5.partial").exists() and time.time() - t0 < 30:
        time.sleep(0.05)
    time.sleep(0.3)
    p.send_signal(signal.SIGTERM)
    assert p.wait(timeout=60) == 130
    sim = granflow.Simulation.resume(out / "checkpoint.gfck", case_file, set={"run.strain": 100000})
    assert sim.steps > 0
    fresh = granflow.Simulation(case_file, set={"run.strain": 100000})
    fresh.step(sim.steps)
    assert bits(sim.positions).tolist() == bits(fresh.positions).tolist()
