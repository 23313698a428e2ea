"""Command line: ``python -m granflow.reproduce {collisions,validation,shear,dt,paper,run-length} [--out DIR]``."""

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m granflow.reproduce", description=__doc__)
    sub = parser.add_subparsers(dest="what", required=True)
    col = sub.add_parser("collisions", help="Table 1, Figs. 1-2, Eq. 6, speed against error")
    col.add_argument("--out", default="docs", help="output folder (default: docs)")
    val = sub.add_parser("validation", help="sheared box: kinetic theory, velocity profile, paper's findings")
    val.add_argument("--out", default="docs", help="output folder (default: docs)")
    shr = sub.add_parser("shear", help="Figs. 3-7 and the nonlinear/linear table from a sweep's results.json")
    shr.add_argument("--results", required=True, help="results.json of granflow sweep (docs/sweeps.md)")
    shr.add_argument("--out", default="docs", help="output folder (default: docs)")
    pap = sub.add_parser("paper", help="docs/ji-shen-2006.md: the paper's statements tested on a sweep's results")
    pap.add_argument("--results", required=True, help="results.json of granflow sweep")
    pap.add_argument("--out", default="docs", help="output folder (default: docs)")
    pap.add_argument("--cost-note", default="", help="a sentence on the sweep's wall time, added after the cost")
    dts = sub.add_parser("dt", help="bulk speed against error of the time step")
    dts.add_argument("--out", default="docs", help="output folder (default: docs)")
    dts.add_argument("--jobs", type=int, default=1, help="runs at a time, separate processes (default: 1)")
    dts.add_argument("--data", help="rewrite the page from the runs saved in this dt-study.json (no runs)")
    rl = sub.add_parser("run-length", help="savings of run.target_relative_error, replayed on a sweep's series")
    rl.add_argument("--sweep", required=True, help="output folder of granflow sweep (with results.json and cases/)")
    rl.add_argument("--out", default="docs", help="output folder (default: docs)")
    args = parser.parse_args(argv)
    if args.what == "dt" and args.jobs < 1:
        parser.error(f"--jobs must be a whole number >= 1, got {args.jobs}")
    if args.what == "collisions":
        from . import collisions

        collisions.write_all(args.out)
    elif args.what == "validation":
        from . import validation

        validation.write_all(args.out)
    elif args.what == "shear":
        from . import shear

        shear.write_all(args.results, args.out)
    elif args.what == "paper":
        from . import paper

        print(paper.write_page(args.results, args.out, args.cost_note))
    elif args.what == "dt":
        from . import dt_study

        dt_study.write_all(args.out, args.jobs, args.data)
    elif args.what == "run-length":
        from . import run_length

        print(run_length.write_all(args.sweep, args.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
