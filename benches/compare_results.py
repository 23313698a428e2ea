"""Compare two sweeps' results.csv files case by case, within their error bars.

    python3 benches/compare_results.py NEW.csv OLD.csv

For tau*_xy, tau*_yy, the coordination number and the contact duration over
t_c: the median and largest relative difference, the difference over the
combined error bar sqrt(err_new^2 + err_old^2) (median, 95th percentile,
largest) and how many cases lie within two combined errors; then how many
cases have the same bits, and each file's summed stepping time and
throughput. Two independent estimates with Gaussian errors give a median
of 0.67 combined errors and about 95 % within two (docs/performance.md,
round 19). Exit status 2 on a missing or unreadable file.
"""
import csv
import math
import statistics as st
import sys

QUANTITIES = ("tau_xy", "tau_yy", "coordination", "contact_duration_over_tc")


def load(path):
    try:
        with open(path, newline="") as f:
            return {r["case_id"]: r for r in csv.DictReader(f)}
    except (OSError, KeyError, csv.Error) as e:
        print(f"compare_results: cannot read {path}: {e}", file=sys.stderr)
        sys.exit(2)


def main():
    if len(sys.argv) != 3:
        print(__doc__.strip().splitlines()[2].strip(), file=sys.stderr)
        sys.exit(2)
    new, old = load(sys.argv[1]), load(sys.argv[2])
    both = [k for k in new if k in old]
    print(f"cases {len(new)} and {len(old)}, {len(both)} in both")
    for q in QUANTITIES:
        rel, z = [], []
        for k in both:
            a, b = new[k].get(q), old[k].get(q)
            if not a or not b:
                continue
            a, b = float(a), float(b)
            ea = float(new[k].get(q + "_err") or 0)
            eb = float(old[k].get(q + "_err") or 0)
            rel.append(abs(a - b) / abs(b))
            if ea + eb > 0:
                z.append(abs(a - b) / math.hypot(ea, eb))
        if not z:
            print(f"{q}: no cases with values and errors in both")
            continue
        print(
            f"{q}: relative difference median {st.median(rel):.4f}, largest {max(rel):.4f}; "
            f"over the combined error median {st.median(z):.2f}, 95th percentile "
            f"{sorted(z)[int(0.95 * len(z))]:.2f}, largest {max(z):.2f}; "
            f"within 2 errors {sum(x < 2 for x in z)} of {len(z)}"
        )
    same = sum(all(new[k][q] == old[k][q] for q in QUANTITIES[:3]) for k in both)
    print(f"the same bits (tau_xy, tau_yy, coordination): {same} of {len(both)}")
    for name, d in (("first", new), ("second", old)):
        w = sum(float(r["wall_seconds"]) for r in d.values())
        ps = sum(float(r["particle_steps_per_second"]) * float(r["wall_seconds"]) for r in d.values())
        print(f"{name}: stepping summed over cases {w:.0f} s, {ps:.3e} particle-steps, {ps / w / 1e6:.2f} M/s per core")


if __name__ == "__main__":
    main()
