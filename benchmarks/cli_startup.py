"""How fast ``ddr-replay --help`` answers (goal: under 0.5 s; evo's CLI takes 0.5 s).

    python benchmarks/cli_startup.py [--runs 10]

Prints the median wall time of ``ddr-replay --help`` and of a bare ``python -c pass``, and their ratio.
"""

from __future__ import annotations

import argparse
import sys

from processes import ddr_replay, median_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=10)
    args = ap.parse_args()
    cmd = [*ddr_replay(), "--help"]
    help_s = median_s(cmd, args.runs)
    bare_s = median_s([sys.executable, "-c", "pass"], args.runs)
    print(
        f"ddr-replay --help: {help_s * 1000:.0f} ms (median of {args.runs}); python -c pass: {bare_s * 1000:.0f} ms; "
        f"ratio {help_s / bare_s:.1f}x; goal < 500 ms: {'met' if help_s < 0.5 else 'NOT met'}"
    )


if __name__ == "__main__":
    main()
