"""Command line: ``python -m granflow.reproduce {collisions} [--out DIR]``."""

import argparse
import sys


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m granflow.reproduce", description=__doc__)
    sub = parser.add_subparsers(dest="what", required=True)
    col = sub.add_parser("collisions", help="Table 1, Figs. 1-2, Eq. 6, speed against error")
    col.add_argument("--out", default="docs", help="output folder (default: docs)")
    args = parser.parse_args(argv)
    if args.what == "collisions":
        from . import collisions

        collisions.write_all(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
