"""Sign-test 95 % intervals of the median per-round ratios in the output of
`granflow-perf --alternate 1,2` (one JSON object per run): per file, the
one-thread cost of the largest box over the smallest and the two-thread
speed-up at the largest box, then all rounds of the files pooled.

The same interval as `granflow_benches::median_interval` (benches/src/lib.rs),
which newer runs print in their summary lines; this script re-reads older
runs from their per-round lines (several runs appended to one file are
read as consecutive rounds).

    python3 benches/intervals.py run1.json run2.json ...
"""
import json, sys


def rank(n, level=0.95):
    cdf, c, s = [], 0.5 ** n, 0.0
    for j in range((n + 1) // 2):
        s += c
        cdf.append(s)
        c *= (n - j) / (j + 1)
    k = 1
    while k < (n + 1) // 2 and 1 - 2 * cdf[k] >= level:
        k += 1
    return k, 1 - 2 * cdf[k - 1]


def interval(v):
    s = sorted(v)
    k, c = rank(len(s))
    return s[k - 1], s[len(s) - k], c


def med(v):
    s = sorted(v); n = len(s)
    return s[n // 2] if n % 2 else 0.5 * (s[n // 2 - 1] + s[n // 2])


def main():
    pool_cost, pool_sp = [], []
    for f in sys.argv[1:]:
        rows = [json.loads(l) for l in open(f) if l.startswith('{') and 'summary' not in l]
        # One dict per round; a file may hold several runs one after another
        # (their round numbers start again), so a round ends when a scene and
        # thread count comes back.
        by, cur = [], {}
        for r in rows:
            key = (r['n_particles'], r['threads'])
            if key in cur:
                by.append(cur)
                cur = {}
            cur[key] = r['particle_steps_per_second']
        if cur:
            by.append(cur)
        ns = sorted({n for d in by for n, _ in d})
        cost, sp = [], []
        for d in by:
            if len(ns) > 1 and (ns[0], 1) in d:
                cost.append(d[(ns[0], 1)] / d[(ns[-1], 1)])
            if (ns[-1], 2) in d:
                sp.append(d[(ns[-1], 2)] / d[(ns[-1], 1)])
        pool_cost += cost; pool_sp += sp
        out = f"{f}: {len(by)} rounds"
        if cost:
            lo, hi, c = interval(cost); out += f"; cost {ns[0]}->{ns[-1]} median {med(cost):.3f} [{lo:.3f}, {hi:.3f}] ({100*c:.1f} %)"
        if sp:
            lo, hi, c = interval(sp); out += f"; 2 threads at {ns[-1]} median {med(sp):.3f} [{lo:.3f}, {hi:.3f}] ({100*c:.1f} %)"
        print(out)
    for name, v in (("cost", pool_cost), ("2 threads", pool_sp)):
        if v:
            lo, hi, c = interval(v)
            print(f"pooled {name}: {len(v)} rounds, median {med(v):.3f} [{lo:.3f}, {hi:.3f}] ({100*c:.1f} %)")


if __name__ == "__main__":
    main()
