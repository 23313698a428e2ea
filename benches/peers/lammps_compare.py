#!/usr/bin/env python3
"""Side-by-side throughput and results of granflow and LAMMPS on identical scenes.

For every law and every point (phi, S) of the grid it
 1. runs `granflow-perf` (benches/src/bin/granflow_perf.rs) on the paper's
    scene, which also exports its initial state (same particles, sizes and
    velocities) as a LAMMPS data file, and reports the law's K, C, beta;
 2. runs LAMMPS (`lmp`, Debian package `lammps`; installed with apt-get when
    missing) from that data file with the same law (below), the same dt,
    shear rate and number of steps (`fix deform ... xy erate GDOT remap v`);
 3. prints the throughput (particle-steps/s, loop time only in both codes),
    their ratio (with --repeat R: the fastest of R runs of each code; with
    --rounds R: the codes alternated R times, granflow then LAMMPS, and the
    median of the R per-round ratios, the median throughputs beside it), and
    the relative differences (granflow - LAMMPS) / |LAMMPS| of tau*_xy,
    tau*_yy and the coordination number averaged over the samples with
    strain > --avg-from (see "Sampling" below).

Usage (from the repository root, after
`CARGO_TARGET_DIR=/work/target-perf cargo build --release -p granflow-benches`):

    python3 benches/peers/lammps_compare.py --law all --grid paper --steps 5000 --json out.json
    python3 benches/peers/lammps_compare.py --law hertz-half --phi 0.6 --s 0.01
    python3 benches/peers/lammps_compare.py --law hertz-quarter --mono      # exact Hertz mapping
    python3 benches/peers/lammps_compare.py --check-laws                    # verify the mapping
    python3 benches/peers/lammps_compare.py --check-trajectory --law hertz-half --types 0
    python3 benches/peers/lammps_compare.py --report out.json > table.md    # markdown tables

Mapping of the paper's laws (normal force only, tension allowed: LAMMPS
`pair granular` does not clamp Fne + Fdamp unless `limit_damping` is given)
onto `pair granular` of LAMMPS 29Sep2021 (R = R_i R_j / (R_i + R_j),
m = m_i m_j / (m_i + m_j), delta the overlap, a = sqrt(R delta)):

* linear, F = K x + C xdot: `hooke K C ... damping velocity`, exact, one
  `pair_coeff * *`.
* Hertz, F = K x^(3/2) + C x^beta xdot: `hertz kn` gives kn a delta, so
  kn = K / sqrt(R).
  - beta = 1/2: `damping viscoelastic` gives eta_n = d a m, i.e. the force
    d m sqrt(R) delta^(1/2) xdot: d = C / (m sqrt(R)).
  - beta = 1/4: `damping tsuji` gives eta_n = alpha sqrt(m kn a) =
    alpha sqrt(m K sqrt(R_act / R_map)) delta^(1/4), where the pair_coeff
    damping value is NOT alpha but a restitution e from which LAMMPS computes
    alpha(e) = 1.2728 - 4.2783 e + 11.087 e^2 - 22.348 e^3 + 27.467 e^4
    - 18.022 e^5 + 4.8218 e^6 (strictly decreasing on [0, 1], from 1.2728
    to 3e-4). The script passes the root e of alpha(e) = C / sqrt(m K)
    (bisection to the last bit; the residual is reported), which is exact
    for the pair values used.
  R and m depend on the pair, LAMMPS coefficients only on the pair of atom
  types: the diameters are binned into --types classes of equal width
  (one atom type each) and every pair_coeff I J uses the geometric mean of
  the smallest and largest value of the pair function over the two classes
  (R for kn; m sqrt(R) for viscoelastic; m sqrt(R / R_map) for tsuji, all
  increasing in both radii). The largest relative error of each coefficient
  over the actual radii of the classes is reported per point ("mapping
  error"); the bound for class width w at diameter d is about
  (1 + w/d)^(1/4) - 1 for kn, (1 + w/d)^(7/4) - 1 for viscoelastic damping
  and (1 + w/d)^(7/8) - 1 for tsuji damping. `--mono` (granflow-perf
  --mono: every grain of diameter D) and `--types 0` (one atom type per
  grain, N (N + 1) / 2 pair_coeff lines: slow to read, and LAMMPS then
  runs with N types, so its throughput is not representative) map exactly.

Sampling. granflow averages the contact stress and the contact count over
every step between two samples (every 100 steps) and takes the kinetic
stress of the sample step. `--lammps-sampling both` (default) runs LAMMPS
twice: a "snapshot" run (pressure and contact/atom of every 100th step only:
the cheapest LAMMPS run, used for the throughput and the ratio) and a
"window" run with granflow's estimator (virial and contact/atom every step,
averaged by fix ave/time; ~25 % slower; its ratio is "ratio_window" in the
JSON), from which the differences of tau*_xy, tau*_yy and Z are computed.
Comparing snapshots with window averages biases short runs that start in a
transient (-12 % on tau*_yy after 300 steps at phi 0.6, S 0.01).

Lees-Edwards timing. `fix deform` changes the box at the end of a step, so
the forces of step n use the tilt of step n-1 (checked: to 1e-13 N), i.e.
the images across y lag by gdot L_y dt (0.003 D per step at S = 0.01, 0.1 D
at S = 10^-0.5); the velocity offset of the ghosts is right. This is a
constant shift of the Lees-Edwards origin (harmless in a steady state) but
perturbs the common start. `--tilt-lead` (default) starts LAMMPS with the
tilt gdot L_y dt, which makes the offsets of every step n >= 1 exact; only
the setup force of step 0 then sees gdot L_y dt too much (one half kick).
`--check-trajectory` prints the largest position and velocity differences
after 1-1000 steps with and without it; `--check-laws` the force of two
grains of different radii (overlap 2e-4 m, closing and opening velocities,
attractive force included) in LAMMPS against the paper law.

The linear law and beta = 1/4 at S = 10^-0.5 and high phi reach overlaps
above R/2, where granflow-perf stops by default: this script passes
--max-overlap (default 1.0, i.e. up to the smaller radius) to granflow-perf;
LAMMPS has no such check.
"""
import argparse
import json
import math
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
LAWS = ["linear", "hertz-quarter", "hertz-half"]
PHIS = [0.40, 0.50, 0.55, 0.60, 0.62, 0.65]
SS = [1e-3, 10 ** -2.5, 1e-2, 10 ** -1.5, 1e-1, 10 ** -0.5]
S_NAMES = {1e-3: "1e-3", 10 ** -2.5: "10^-2.5", 1e-2: "1e-2", 10 ** -1.5: "10^-1.5",
           1e-1: "1e-1", 10 ** -0.5: "10^-0.5"}
TANGENTIAL = "tangential linear_nohistory 0.0 0.0"


def ensure_lammps():
    if shutil.which("lmp"):
        return "lmp"
    print("lmp not found: installing the Debian package lammps", file=sys.stderr)
    subprocess.run(["apt-get", "install", "-y", "lammps"], check=True)
    return "lmp"


# ---------------------------------------------------------------- law mapping

def tsuji_alpha(e):
    """alpha(e) exactly as LAMMPS 29Sep2021 pair granular computes it."""
    return (1.2728 - 4.2783 * e + 11.087 * e * e - 22.348 * e * e * e + 27.467 * e ** 4
            - 18.022 * e ** 5 + 4.8218 * e ** 6)


def tsuji_e(alpha):
    """The restitution e in [0, 1] with tsuji_alpha(e) = alpha (decreasing)."""
    lo, hi = 0.0, 1.0
    if not tsuji_alpha(hi) <= alpha <= tsuji_alpha(lo):
        raise ValueError(f"tsuji alpha {alpha} outside [alpha(1), alpha(0)]")
    while True:
        mid = 0.5 * (lo + hi)
        if mid in (lo, hi):
            break
        if tsuji_alpha(mid) > alpha:
            lo = mid
        else:
            hi = mid
    return min((lo, hi), key=lambda e: abs(tsuji_alpha(e) - alpha))


def reff(a, b):
    return a * b / (a + b)


def sphere_mass(r, rho):
    return 4.0 / 3.0 * math.pi * r ** 3 * rho


def pair_coeffs(law, k, c, beta, classes, rho):
    """pair_coeff lines and mapping errors for `classes` = [(r_lo, r_hi), ...]
    (radius range of each atom type, type = index + 1)."""
    if law == "linear":
        return [f"pair_coeff * * hooke {k!r} {c!r} {TANGENTIAL} damping velocity"], {
            "kn": 0.0, "damping": 0.0, "tsuji_alpha_residual": 0.0}
    if beta not in (0.25, 0.5):
        raise ValueError(f"no LAMMPS damping model for beta = {beta}")
    meff = lambda a, b: reff(sphere_mass(a, rho), sphere_mass(b, rho))
    lines, err_k, err_d, resid = [], 0.0, 0.0, 0.0
    for i, (ilo, ihi) in enumerate(classes):
        for j in range(i, len(classes)):
            jlo, jhi = classes[j]
            r_lo, r_hi = reff(ilo, jlo), reff(ihi, jhi)
            r_map = math.sqrt(r_lo * r_hi)
            kn = k / math.sqrt(r_map)
            err_k = max(err_k, math.sqrt(math.sqrt(r_hi / r_lo)) - 1.0)
            if beta == 0.5:
                g = lambda a, b: meff(a, b) * math.sqrt(reff(a, b))
                g_lo, g_hi = g(ilo, jlo), g(ihi, jhi)
                d = c / math.sqrt(g_lo * g_hi)
                err_d = max(err_d, math.sqrt(g_hi / g_lo) - 1.0)
                lines.append(f"pair_coeff {i + 1} {j + 1} hertz {kn!r} {d!r} {TANGENTIAL} damping viscoelastic")
            else:
                h = lambda a, b: meff(a, b) * math.sqrt(reff(a, b) / r_map)
                h_lo, h_hi = h(ilo, jlo), h(ihi, jhi)
                alpha = c / math.sqrt(k * math.sqrt(h_lo * h_hi))
                e = tsuji_e(alpha)
                resid = max(resid, abs(tsuji_alpha(e) / alpha - 1.0))
                err_d = max(err_d, math.sqrt(math.sqrt(h_hi / h_lo)) - 1.0)
                lines.append(f"pair_coeff {i + 1} {j + 1} hertz {kn!r} {e!r} {TANGENTIAL} damping tsuji")
    return lines, {"kn": err_k, "damping": err_d, "tsuji_alpha_residual": resid}


def retype(src, dst, ntypes):
    """Rewrite granflow's one-type data file with one atom type per diameter
    class (ntypes classes of equal width between the smallest and the largest
    diameter; 0: one type per atom). Returns the radius range of each type."""
    lines = open(src).read().split("\n")
    a0 = lines.index("Atoms # sphere") + 2
    a1 = lines.index("Velocities") - 1
    atoms = [l.split() for l in lines[a0:a1] if l.strip()]
    diams = [float(a[2]) for a in atoms]
    dmin, dmax = min(diams), max(diams)
    if ntypes == 0:
        order = sorted(range(len(atoms)), key=lambda i: diams[i])
        cls = [0] * len(atoms)
        for t, i in enumerate(order):
            cls[i] = t
        n = len(atoms)
    else:
        n = 1 if dmax == dmin else ntypes
        w = (dmax - dmin) / n
        cls = [0 if w == 0 else min(int((d - dmin) / w), n - 1) for d in diams]
    used = sorted(set(cls))
    renum = {c: t for t, c in enumerate(used)}
    ranges = [[math.inf, -math.inf] for _ in used]
    out = lines[:a0]
    for a, d, c in zip(atoms, diams, cls):
        t = renum[c]
        ranges[t][0] = min(ranges[t][0], 0.5 * d)
        ranges[t][1] = max(ranges[t][1], 0.5 * d)
        out.append(" ".join([a[0], str(t + 1)] + a[2:]))
    out += lines[a1:]
    out = [f"{len(used)} atom types" if l.strip() == "1 atom types" else l for l in out]
    with open(dst, "w") as f:
        f.write("\n".join(out))
    bound = 0.0 if n == 1 or ntypes == 0 else (dmax - dmin) / n / dmin
    return [tuple(r) for r in ranges], bound


# ---------------------------------------------------------------- the two codes

def granflow(exe, law, phi, s, a, data, final=None):
    cmd = [exe, "--law", law, "--phi", str(phi), "--s", str(s), "--steps", str(a.steps),
           "--threads", str(a.threads), "--skin", str(a.skin), "--avg-from-strain", str(a.avg_from),
           "--side", str(a.side), "--max-overlap", str(a.max_overlap), "--export-lammps", data]
    if a.mono:
        cmd.append("--mono")
    if final:
        cmd += ["--export-final", final]
    if a.repeat > 1:
        cmd += ["--repeat", str(a.repeat)]
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise RuntimeError("granflow-perf: " + (p.stderr.strip().splitlines() or ["?"])[-1])
    runs = [json.loads(l) for l in p.stdout.strip().splitlines() if l.startswith("{")]
    best = max(runs, key=lambda r: r["particle_steps_per_second"])
    best["all_particle_steps_per_second"] = [r["particle_steps_per_second"] for r in runs]
    return best


def lammps(lmp, data, coeffs, g, a, workdir, sampling, final=None):
    out = os.path.join(workdir, "avg.txt")
    screen = os.path.join(workdir, "screen.txt")
    every = 100
    d = g["mean_diameter"]
    args = [lmp, "-in", os.path.join(HERE, "in.granflow_shear.lmp"), "-log", "none",
            "-screen", screen, "-var", "data", data, "-var", "coeffs", coeffs,
            "-var", "gdot", repr(g["shear_rate_per_s"]), "-var", "dt", repr(g["dt"]),
            "-var", "steps", str(a.steps), "-var", "skin", repr(a.lammps_skin * d),
            "-var", "every", str(every), "-var", "avgevery", str(1 if sampling == "window" else every),
            "-var", "out", out, "-var", "final", final or "none", "-var", "dumpfinal", "1" if final else "0"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    p = subprocess.run(args, env=env, cwd=workdir, capture_output=True, text=True)
    text = open(screen).read() if os.path.exists(screen) else ""
    m = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", text)
    if p.returncode != 0 or not m:
        err = [l for l in text.splitlines() if "ERROR" in l] or text.splitlines()[-1:] or ["?"]
        raise RuntimeError("lammps: " + err[-1].strip())
    loop, nat = float(m.group(1)), int(m.group(4))
    read = lambda fn: [tuple(float(x) for x in l.split()) for l in open(fn) if not l.startswith("#")]
    # rows: step, P_yy, P_xy (kinetic + contact), contact count
    kin = {r[0]: r for r in read(out + ".ke")}
    rows = [(v[0], kin[v[0]][1] + v[1], kin[v[0]][2] + v[2], v[3]) for v in read(out + ".virial") if v[0] in kin]
    gdot, dt = g["shear_rate_per_s"], g["dt"]
    scale = 1.0 / (g["density"] * d * d * gdot * gdot)
    tail = [r for r in rows if r[0] * dt * gdot > a.avg_from] or rows
    mean = lambda k: sum(r[k] for r in tail) / len(tail)
    return {
        "engine": "lammps", "sampling": sampling, "n_particles": nat, "steps": a.steps, "loop_seconds": loop,
        "particle_steps_per_second": nat * a.steps / loop,
        "tau_yy": mean(1) * scale, "tau_xy": -mean(2) * scale,
        "coordination": mean(3) / nat, "avg_samples": len(tail),
    }


def median_speeds(r):
    """Median throughput (particle-steps/s) of granflow and LAMMPS over the
    rounds of a result (results written before --rounds: their one run)."""
    rounds = r.get("rounds") or [[r["granflow"]["particle_steps_per_second"],
                                  r["lammps"]["particle_steps_per_second"]]]
    return statistics.median([x for x, _ in rounds]), statistics.median([y for _, y in rounds])


def rel(a, b):
    return (a - b) / abs(b) if b else float("nan")


def lead_tilt(path, g):
    """Start the LAMMPS box with the tilt of step 1 (see --tilt-lead)."""
    text = open(path).read()
    ly = float(re.search(r"^0 (\S+) ylo yhi$", text, re.M).group(1))
    tilt = g["shear_rate_per_s"] * ly * g["dt"]
    assert "\n0 0 0 xy xz yz\n" in text
    with open(path, "w") as f:
        f.write(text.replace("\n0 0 0 xy xz yz\n", f"\n{tilt!r} 0 0 xy xz yz\n"))


def one_point(lmp, law, phi, s, a, work):
    data = os.path.join(work, "initial.data")
    typed = os.path.join(work, "typed.data")
    coeffs = os.path.join(work, "coeffs.lmp")
    t0 = time.time()
    g = granflow(a.exe, law, phi, s, a, data)
    classes, bound = retype(data, typed, 1 if law == "linear" else a.types)
    lines, err = pair_coeffs(law, g["law_k"], g["law_c"], g["law_beta"], classes, g["density"])
    if a.tilt_lead:
        lead_tilt(typed, g)
    err["class_width_over_d"] = bound
    err["types"] = len(classes)
    with open(coeffs, "w") as f:
        f.write("\n".join(lines) + "\n")
    t1 = time.time()

    def fastest_lammps(mode):
        runs = [lammps(lmp, typed, coeffs, g, a, work, mode) for _ in range(a.repeat)]
        best = max(runs, key=lambda r: r["particle_steps_per_second"])
        best["all_particle_steps_per_second"] = [r["particle_steps_per_second"] for r in runs]
        return best

    modes = ["snapshot", "window"] if a.lammps_sampling == "both" else [a.lammps_sampling]
    best = {mode: fastest_lammps(mode) for mode in modes}
    # throughput: the cheapest LAMMPS run; results: the estimator of granflow when run
    speed = best.get("snapshot", best.get("window"))
    l = best.get("window", speed)
    # --rounds R: R - 1 more rounds of granflow then LAMMPS (the throughput
    # sampling), each as above; the ratio is the median of the per-round ratios
    rounds = [[g["particle_steps_per_second"], speed["particle_steps_per_second"]]]
    for _ in range(a.rounds - 1):
        gk = granflow(a.exe, law, phi, s, a, data)
        lk = fastest_lammps(speed["sampling"])
        rounds.append([gk["particle_steps_per_second"], lk["particle_steps_per_second"]])
    t2 = time.time()
    return {"law": law, "phi": phi, "s": s, "granflow": g, "lammps": speed, "lammps_window": best.get("window"),
            "mapping_error": err, "rounds": rounds,
            "ratio": statistics.median([x / y for x, y in rounds]),
            "ratio_window": (g["particle_steps_per_second"] / best["window"]["particle_steps_per_second"]
                             if "window" in best else None),
            "d_tau_xy": rel(g["tau_xy"], l["tau_xy"]), "d_tau_yy": rel(g["tau_yy"], l["tau_yy"]),
            "d_coordination": rel(g["coordination"], l["coordination"]),
            "granflow_process_seconds": t1 - t0, "lammps_process_seconds": t2 - t1}


# ---------------------------------------------------------------- checks, report

def check_laws(lmp, exe):
    """Two grains of different radii, overlap delta, closing (and opening)
    velocity: the force of LAMMPS (run 0) against the paper law."""
    g = {}
    for law in LAWS:
        p = subprocess.run([exe, "--law", law, "--steps", "1", "--side", "4"], capture_output=True,
                           text=True, check=True)
        g[law] = json.loads(p.stdout.strip().splitlines()[-1])
    r1, r2, rho, delta = 0.0046, 0.0054, 1000.0, 2.0e-4
    worst = 0.0
    with tempfile.TemporaryDirectory() as work:
        for law in LAWS:
            k, c, beta = g[law]["law_k"], g[law]["law_c"], g[law]["law_beta"]
            lines, _ = pair_coeffs(law, k, c, beta, [(r1, r1), (r2, r2)], rho)
            for xdot in (0.5, -2.0, -10.0):
                x1, x2 = 0.04, 0.04 + r1 + r2 - delta
                data = os.path.join(work, "two.data")
                with open(data, "w") as f:
                    f.write(f"two grains\n\n2 atoms\n2 atom types\n\n0 0.1 xlo xhi\n0 0.1 ylo yhi\n"
                            f"0 0.1 zlo zhi\n\nAtoms # sphere\n\n1 1 {2 * r1!r} {rho!r} {x1!r} 0.05 0.05\n"
                            f"2 2 {2 * r2!r} {rho!r} {x2!r} 0.05 0.05\n\nVelocities\n\n"
                            f"1 {0.5 * xdot!r} 0 0 0 0 0\n2 {-0.5 * xdot!r} 0 0 0 0 0\n")
                inp = os.path.join(work, "in.two")
                with open(inp, "w") as f:
                    f.write("units si\natom_style sphere\nboundary p p p\ncomm_modify vel yes\natom_modify map array\n"
                            f"read_data {data}\npair_style granular\n" + "\n".join(lines) +
                            "\nvariable f equal fx[2]\nrun 0\nprint \"FX2 ${f}\"\n")
                out = subprocess.run([lmp, "-in", inp, "-log", "none"], capture_output=True,
                                     text=True, check=True, cwd=work).stdout
                f_lmp = float(re.search(r"^FX2 (\S+)", out, re.M).group(1))
                f_law = k * delta ** g[law]["law_alpha"] + c * delta ** beta * xdot
                worst = max(worst, abs(f_lmp / f_law - 1.0))
                print(f"{law:14s} xdot {xdot:+5.2f} m/s: paper law {f_law:+.12e} N, "
                      f"LAMMPS {f_lmp:+.12e} N, rel. diff {f_lmp / f_law - 1.0:+.2e}")
    print(f"largest relative difference {worst:.2e}")
    return worst


def check_trajectory(lmp, a):
    """Both codes from the same state for 1, 10, 100, 1000 steps: largest
    position and velocity differences (granflow-perf --export-final against
    LAMMPS write_dump), with and without --tilt-lead."""
    law = LAWS[0] if a.law == "all" else a.law
    with tempfile.TemporaryDirectory() as work:
        data, typed, coeffs = (os.path.join(work, f) for f in ("initial.data", "typed.data", "coeffs.lmp"))
        gf, lf = os.path.join(work, "gf.txt"), os.path.join(work, "lmp.txt")
        for lead in (False, True):
            for n in (1, 10, 100, 1000):
                a.steps = n
                g = granflow(a.exe, law, a.phi, a.s, a, data, final=gf)
                classes, _ = retype(data, typed, 1 if law == "linear" else a.types)
                lines, _ = pair_coeffs(law, g["law_k"], g["law_c"], g["law_beta"], classes, g["density"])
                open(coeffs, "w").write("\n".join(lines) + "\n")
                if lead:
                    lead_tilt(typed, g)
                lammps(lmp, typed, coeffs, g, a, work, "snapshot", final=lf)
                x = {int(l.split()[0]): [float(v) for v in l.split()[1:]] for l in open(gf)}
                y = {}
                for l in open(lf):
                    p = l.split()
                    if len(p) == 7 and p[0].isdigit():
                        y[int(p[0])] = [float(v) for v in p[1:]]
                box = float(re.search(r"^0 (\S+) xlo xhi$", open(data).read(), re.M).group(1))
                dx, dv, skipped = 0.0, 0.0, 0
                for i, u in x.items():
                    d = [u[k] - y[i][k] for k in range(3)]
                    d = [t - box * round(t / box) for t in d]
                    if abs(u[1] - y[i][1]) > 0.5 * box:   # crossed y in one code only
                        skipped += 1
                        continue
                    dx = max(dx, max(abs(t) for t in d))
                    dv = max(dv, max(abs(u[k] - y[i][k]) for k in range(3, 6)))
                v0 = g["shear_rate_per_s"] * g["mean_diameter"]
                print(f"{law} tilt lead {'on ' if lead else 'off'} {n:5d} steps: max |dx| = {dx / g['mean_diameter']:.2e} D, "
                      f"max |dv| = {dv / v0:.2e} gdot D ({skipped} grains crossed y in one code only)", flush=True)


def report(files):
    res = []
    for fn in files:
        j = json.load(open(fn))
        res += j["results"] if isinstance(j, dict) else j
    for law in LAWS:
        rows = [r for r in res if r["law"] == law]
        if not rows:
            continue
        print(f"\n### {law}\n")
        print("| phi | S | N | granflow (M/s) | LAMMPS (M/s) | ratio | ratio vs window run | Δtau*_xy | Δtau*_yy | ΔZ |")
        print("|---|---|---|---|---|---|---|---|---|---|")
        ratios = []
        for r in sorted(rows, key=lambda r: (r["phi"], r["s"])):
            s = S_NAMES.get(r["s"], f"{r['s']:.3g}")
            if "error" in r:
                print(f"| {r['phi']:.2f} | {s} | — | — | — | — | — | {r['error']} | | |")
                continue
            g = r["granflow"]
            ratios.append(r["ratio"])
            gs, ls = median_speeds(r)
            print(f"| {r['phi']:.2f} | {s} | {g['n_particles']} | {gs / 1e6:.2f} | "
                  f"{ls / 1e6:.2f} | {r['ratio']:.2f} | "
                  f"{'—' if r.get('ratio_window') is None else format(r['ratio_window'], '.2f')} | "
                  f"{100 * r['d_tau_xy']:+.2f} % | "
                  f"{100 * r['d_tau_yy']:+.2f} % | {100 * r['d_coordination']:+.2f} % |")
        if ratios:
            hit = sum(x >= 5.0 for x in ratios)
            print(f"\nratio min / median / max: {min(ratios):.2f} / {statistics.median(ratios):.2f} / "
                  f"{max(ratios):.2f} over {len(ratios)} points; >= 5x at {hit} of {len(ratios)}.")
            rw = [r["ratio_window"] for r in rows if r.get("ratio_window")]
            if rw:
                print(f"Against the window run: {min(rw):.2f} / {statistics.median(rw):.2f} / {max(rw):.2f}; "
                      f">= 5x at {sum(x >= 5.0 for x in rw)} of {len(rw)}.")
            e = [r["mapping_error"] for r in rows if "mapping_error" in r]
            if e and law != "linear":
                print(f"Mapping error (largest over the points): kn {100 * max(x['kn'] for x in e):.2f} %, "
                      f"damping {100 * max(x['damping'] for x in e):.2f} %, "
                      f"{max(x['types'] for x in e)} atom types.")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--law", choices=LAWS + ["all"], default="linear")
    ap.add_argument("--grid", choices=["paper", "point"], default="point",
                    help="paper: phi 0.40 0.50 0.55 0.60 0.62 0.65 x S 1e-3 ... 10^-0.5 (36 points)")
    ap.add_argument("--phi", type=float, default=0.6)
    ap.add_argument("--s", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--side", type=float, default=10.0, help="box side (D)")
    ap.add_argument("--threads", type=int, default=1, help="granflow threads (LAMMPS: one process)")
    ap.add_argument("--skin", type=float, default=0.2, help="granflow skin (D)")
    ap.add_argument("--lammps-skin", type=float, default=0.2, help="LAMMPS skin (D)")
    ap.add_argument("--avg-from", type=float, default=0.0, help="average samples after this strain")
    ap.add_argument("--types", type=int, default=16,
                    help="Hertz laws: atom types (diameter classes of equal width); 0: one per grain (exact)")
    ap.add_argument("--mono", action="store_true", help="monodisperse grains (Hertz maps exactly)")
    ap.add_argument("--max-overlap", type=float, default=1.0,
                    help="granflow-perf --max-overlap (fraction of the smaller radius, <= 1)")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run each code this many times per point and keep the fastest (same results)")
    ap.add_argument("--rounds", type=int, default=1,
                    help="alternate the two codes this many times per point (granflow, LAMMPS, granflow, ...); "
                    "the ratio is the median of the per-round ratios (robust to a noisy machine)")
    ap.add_argument("--lammps-sampling", choices=["both", "window", "snapshot"], default="both",
                    help="window: contact stress and contact count averaged over every step between samples "
                    "(granflow's estimator; LAMMPS then evaluates them every step, ~25%% slower); snapshot: "
                    "values of every 100th step only; both (default): throughput from a snapshot run, "
                    "stresses and Z from a window run")
    ap.add_argument("--tilt-lead", action=argparse.BooleanOptionalAction, default=True,
                    help="start LAMMPS with the box tilt of step 1 (fix deform changes the box at the end "
                    "of a step, so the forces of step n see the tilt of step n-1)")
    ap.add_argument("--tune-skin", action="store_true", help="LAMMPS and granflow at skins 0.1-0.4 D")
    ap.add_argument("--check-laws", action="store_true", help="two-grain force check of the mapping, then exit")
    ap.add_argument("--check-trajectory", action="store_true",
                    help="position/velocity differences after 1-1000 steps at --phi/--s, then exit")
    ap.add_argument("--report", nargs="+", metavar="JSON", help="print markdown tables of --json files, then exit")
    ap.add_argument("--exe", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")),
                                                  "release", "granflow-perf"))
    ap.add_argument("--json", help="write all results to this file (rewritten after every point)")
    a = ap.parse_args()
    if a.report:
        report(a.report)
        return
    lmp = ensure_lammps()
    if a.check_laws:
        sys.exit(0 if check_laws(lmp, a.exe) < 1e-9 else 1)
    if a.check_trajectory:
        check_trajectory(lmp, a)
        return
    laws = LAWS if a.law == "all" else [a.law]
    points = [(p, s) for p in PHIS for s in SS] if a.grid == "paper" else [(a.phi, a.s)]
    results = []
    start = time.time()
    with tempfile.TemporaryDirectory() as work:
        if a.tune_skin:
            for sk in [0.1, 0.15, 0.2, 0.3, 0.4]:
                a.skin = a.lammps_skin = sk
                r = one_point(lmp, laws[0], a.phi, a.s, a, work)
                print(f"skin {sk:4.2f} D: granflow {r['granflow']['particle_steps_per_second']:.3e}  "
                      f"lammps {r['lammps']['particle_steps_per_second']:.3e}", flush=True)
            return
        for law in laws:
            print(f"law {law}, {a.steps} steps" + (", monodisperse" if a.mono else ""))
            print(f"{'phi':>5} {'S':>8} {'N':>5} {'granflow':>10} {'lammps':>10} {'ratio':>6} {'r(win)':>6} "
                  f"{'d tau_xy':>9} {'d tau_yy':>9} {'d Z':>8} {'map kn':>7} {'map C':>7}", flush=True)
            for phi, s in points:
                try:
                    r = one_point(lmp, law, phi, s, a, work)
                except (RuntimeError, ValueError, subprocess.SubprocessError, OSError) as e:
                    print(f"{phi:5.2f} {s:8.2e} failed: {e}", flush=True)
                    results.append({"law": law, "phi": phi, "s": s, "error": str(e)})
                else:
                    g, m = r["granflow"], r["mapping_error"]
                    gs, ls = median_speeds(r)
                    print(f"{phi:5.2f} {s:8.2e} {g['n_particles']:5d} {gs:10.3e} "
                          f"{ls:10.3e} {r['ratio']:6.2f} {r['ratio_window'] or math.nan:6.2f} "
                          f"{r['d_tau_xy']:+9.3f} "
                          f"{r['d_tau_yy']:+9.3f} {r['d_coordination']:+8.3f} {m['kn']:7.1e} {m['damping']:7.1e}",
                          flush=True)
                    results.append(r)
                if a.json:
                    with open(a.json, "w") as f:
                        json.dump({"command": sys.argv, "args": vars(a), "results": results}, f, indent=1)
    print(f"total wall time {time.time() - start:.0f} s", flush=True)


if __name__ == "__main__":
    main()
