"""Two threads against one thread on each CPU, in the same rounds.

On a VM whose CPUs run at different and changing speeds (docs/performance.md,
rounds 17-18), "one thread" is not one number: an unpinned run lands on
either CPU or moves between them. This script runs, per round and in turn,
`granflow-perf` (separate processes, the same arguments)

    t1  one thread, unpinned
    c0  one thread pinned to CPU 0 (os.sched_setaffinity, as `taskset -c 0`)
    c1  one thread pinned to CPU 1
    t2  two threads, unpinned

and prints per slot the median particle-steps/s and, with sign-test 95 %
intervals of the median over the rounds (benches/intervals.py):

    t2 / t1          the speed-up against an unpinned one-thread run;
    t2 / mean(c0,c1) the speed-up against one thread on the mean CPU;
    t2 / (c0 + c1)   the parallel efficiency (1 when two threads run as
                     fast as the two CPUs' one-thread runs added).

    python3 benches/two_threads.py ROUNDS EXE [granflow-perf arguments ...]
    python3 benches/two_threads.py 10 target/release/granflow-perf \
        --n 1e5 --steps 500 --skin 0.2 --max-overlap 1.0 --state /tmp/s1e5.ckpt

Every run's JSON line is appended to two_threads.jsonl (with its slot and
round) in the working directory.
"""
import json
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from intervals import interval, med  # noqa: E402

SLOTS = [("t1", None, 1), ("c0", 0, 1), ("c1", 1, 1), ("t2", None, 2)]


def run(exe, args, cpu, threads):
    pre = (lambda: os.sched_setaffinity(0, {cpu})) if cpu is not None else None
    out = subprocess.run(
        [exe, *args, "--threads", str(threads)],
        check=True, capture_output=True, text=True, preexec_fn=pre,
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    if len(sys.argv) < 3:
        sys.exit(__doc__)
    rounds, exe, args = int(sys.argv[1]), sys.argv[2], sys.argv[3:]
    if os.cpu_count() < 2:
        sys.exit("two_threads.py: needs two CPUs")
    speed = {s: [] for s, _, _ in SLOTS}
    with open("two_threads.jsonl", "a") as log:
        for r in range(rounds):
            for slot, cpu, threads in SLOTS:
                d = run(exe, args, cpu, threads)
                speed[slot].append(d["particle_steps_per_second"] / 1e6)
                log.write(json.dumps({"slot": slot, "round": r, **d}) + "\n")
            print(" ".join(f"{s} {speed[s][-1]:6.2f}" for s, _, _ in SLOTS), flush=True)
    for s, _, _ in SLOTS:
        print(f"{s}: median {med(speed[s]):.2f} M/s")
    t1, c0, c1, t2 = (speed[s] for s, _, _ in SLOTS)
    ratios = {
        "t2 / t1": [b / a for a, b in zip(t1, t2)],
        "t2 / mean(c0, c1)": [b / (0.5 * (x + y)) for x, y, b in zip(c0, c1, t2)],
        "t2 / (c0 + c1)": [b / (x + y) for x, y, b in zip(c0, c1, t2)],
        "c1 / c0": [y / x for x, y in zip(c0, c1)],
    }
    for name, v in ratios.items():
        lo, hi, cover = interval(v)
        print(f"{name}: median {med(v):.3f} [{lo:.3f}, {hi:.3f}] ({100 * cover:.1f} %, {len(v)} rounds)")


if __name__ == "__main__":
    main()
