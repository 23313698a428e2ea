#!/usr/bin/env python3
"""Side-by-side throughput and results of granflow and LAMMPS on identical scenes.

For every point (phi, S) of the grid it
 1. runs `granflow-perf` (benches/src/bin/granflow_perf.rs) on the paper's
    scene, which also exports its initial state (same particles, sizes and
    velocities) as a LAMMPS data file;
 2. runs LAMMPS (`lmp`, Debian package `lammps`; installed with apt-get when
    missing) from that data file with the same law (linear: `pair granular
    hooke K C ... damping velocity`, exact), the same dt, shear rate and
    number of steps (`fix deform ... xy erate GDOT remap v`);
 3. prints the throughput (particle-steps/s, loop time only in both codes),
    their ratio, and the relative differences of tau*_xy, tau*_yy and the
    coordination number averaged over the samples with strain > --avg-from.

Usage (from the repository root, after
`CARGO_TARGET_DIR=/work/target-perf cargo build --release -p granflow-benches`):

    python3 benches/peers/lammps_compare.py --grid paper --steps 20000
    python3 benches/peers/lammps_compare.py --phi 0.6 --s 0.01 --tune-skin

Only the linear law maps exactly onto LAMMPS; see docs/performance.md for
the Hertz laws (kn = K / sqrt(R_eff) and damping per pair of atom types).
"""
import argparse
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
D = 0.01  # mean diameter (m)
K_LINEAR, C_LINEAR = 1.0e4, 0.52  # paper Table 1, e = 0.6
PHIS = [0.40, 0.50, 0.55, 0.60, 0.62, 0.65]
SS = [1e-3, 10 ** -2.5, 1e-2, 10 ** -1.5, 1e-1, 10 ** -0.5]


def ensure_lammps():
    if shutil.which("lmp"):
        return "lmp"
    print("lmp not found: installing the Debian package lammps", file=sys.stderr)
    subprocess.run(["apt-get", "install", "-y", "lammps"], check=True)
    return "lmp"


def granflow(exe, phi, s, steps, threads, skin, avg_from, data, side):
    cmd = [exe, "--law", "linear", "--phi", str(phi), "--s", str(s),
           "--steps", str(steps), "--threads", str(threads), "--skin", str(skin),
           "--avg-from-strain", str(avg_from), "--side", str(side)]
    if data:
        cmd += ["--export-lammps", data]
    out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def lammps(lmp, data, g, steps, skin_d, avg_from, workdir):
    out = os.path.join(workdir, "avg.txt")
    every = 100
    args = [lmp, "-in", os.path.join(HERE, "in.granflow_shear.lmp"), "-log", "none",
            "-screen", "none" if False else os.path.join(workdir, "screen.txt"),
            "-var", "data", data, "-var", "kn", repr(K_LINEAR), "-var", "eta", repr(C_LINEAR),
            "-var", "gdot", repr(g["shear_rate_per_s"]), "-var", "dt", repr(g["dt"]),
            "-var", "steps", str(steps), "-var", "skin", repr(skin_d * D),
            "-var", "every", str(every), "-var", "out", out]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    subprocess.run(args, check=True, env=env, cwd=workdir)
    screen = open(os.path.join(workdir, "screen.txt")).read()
    m = re.search(r"Loop time of ([0-9.eE+-]+) on (\d+) procs for (\d+) steps with (\d+) atoms", screen)
    loop, nat = float(m.group(1)), int(m.group(4))
    rows = []
    for line in open(out):
        if line.startswith("#"):
            continue
        step, pyy, pxy, cn = (float(x) for x in line.split())
        rows.append((step, pyy, pxy, cn))
    gdot, dt = g["shear_rate_per_s"], g["dt"]
    scale = 1.0 / (1000.0 * D * D * gdot * gdot)
    tail = [r for r in rows if r[0] * dt * gdot > avg_from] or rows
    mean = lambda k: sum(r[k] for r in tail) / len(tail)
    return {
        "engine": "lammps", "n_particles": nat, "steps": steps, "loop_seconds": loop,
        "particle_steps_per_second": nat * steps / loop,
        "tau_yy": mean(1) * scale, "tau_xy": -mean(2) * scale,
        "coordination": mean(3) / nat, "avg_samples": len(tail),
    }


def rel(a, b):
    return (a - b) / abs(b) if b else float("nan")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", choices=["paper", "point"], default="point")
    ap.add_argument("--phi", type=float, default=0.6)
    ap.add_argument("--s", type=float, default=0.01)
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--side", type=float, default=10.0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--skin", type=float, default=0.2, help="granflow skin (D)")
    ap.add_argument("--lammps-skin", type=float, default=0.2, help="LAMMPS skin (D)")
    ap.add_argument("--avg-from", type=float, default=0.0, help="average samples after this strain")
    ap.add_argument("--tune-skin", action="store_true", help="LAMMPS and granflow at skins 0.1-0.4 D")
    ap.add_argument("--exe", default=os.path.join(os.environ.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target")), "release", "granflow-perf"))
    ap.add_argument("--json", help="write all results to this file")
    a = ap.parse_args()
    lmp = ensure_lammps()
    points = [(p, s) for p in PHIS for s in SS] if a.grid == "paper" else [(a.phi, a.s)]
    results = []
    with tempfile.TemporaryDirectory() as work:
        data = os.path.join(work, "initial.data")
        if a.tune_skin:
            for sk in [0.1, 0.15, 0.2, 0.3, 0.4]:
                g = granflow(a.exe, a.phi, a.s, a.steps, a.threads, sk, a.avg_from, data, a.side)
                l = lammps(lmp, data, g, a.steps, sk, a.avg_from, work)
                print(f"skin {sk:4.2f} D: granflow {g['particle_steps_per_second']:.3e}  lammps {l['particle_steps_per_second']:.3e}", flush=True)
            return
        print(f"{'phi':>5} {'S':>8} {'N':>5} {'granflow':>10} {'lammps':>10} {'ratio':>6} {'d tau_xy':>9} {'d tau_yy':>9} {'d Z':>8}")
        for phi, s in points:
            g = granflow(a.exe, phi, s, a.steps, a.threads, a.skin, a.avg_from, data, a.side)
            l = lammps(lmp, data, g, a.steps, a.lammps_skin, a.avg_from, work)
            r = g["particle_steps_per_second"] / l["particle_steps_per_second"]
            print(f"{phi:5.2f} {s:8.2e} {g['n_particles']:5d} {g['particle_steps_per_second']:10.3e} "
                  f"{l['particle_steps_per_second']:10.3e} {r:6.2f} {rel(g['tau_xy'], l['tau_xy']):+9.3f} "
                  f"{rel(g['tau_yy'], l['tau_yy']):+9.3f} {rel(g['coordination'], l['coordination']):+8.3f}", flush=True)
            results.append({"phi": phi, "s": s, "granflow": g, "lammps": l, "ratio": r})
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
