"""A competing load for the two-thread measurements (docs/performance.md, round 20).

    taskset -c 1 python3 benches/busy.py ON_MS PERIOD_MS SECONDS

Spins for ON_MS milliseconds in every PERIOD_MS, for SECONDS, on the CPU that
taskset gives it: another process taking ON_MS / PERIOD_MS of one vCPU, as a
neighbour on a shared host would. Exits with 2 on bad arguments.
"""

import sys
import time


def main():
    try:
        on_ms, period_ms, seconds = (float(a) for a in sys.argv[1:4])
        if len(sys.argv) != 4 or not (0 <= on_ms <= period_ms and period_ms > 0 and seconds >= 0):
            raise ValueError
    except ValueError:
        print("usage: busy.py ON_MS PERIOD_MS SECONDS (0 <= ON_MS <= PERIOD_MS, PERIOD_MS > 0)", file=sys.stderr)
        sys.exit(2)
    on, period = on_ms / 1e3, period_ms / 1e3
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t = time.monotonic()
        while time.monotonic() - t < on:
            pass
        time.sleep(max(0.0, period - on))


if __name__ == "__main__":
    main()
