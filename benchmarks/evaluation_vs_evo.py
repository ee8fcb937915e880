"""``ddr-replay ape`` / ``rpe`` against evo: the same numbers, and the whole process's time.

    python benchmarks/evaluation_vs_evo.py [--runs 5] [--evo-bin DIR] [--log PATH REF EST]

Writes a Nav2-like MCAP log (an /odom at 50 Hz drifting in 3-D against a /ground_truth pose at
20 Hz, 8,000 messages) unless ``--log`` names one, then for each of a dozen settings runs
``ddr-replay ape|rpe LOG REF EST --json`` and ``evo_ape|evo_rpe mcap LOG REF EST --save_results``
and prints both rmse values, their relative difference and the pair counts. Last, the wall time of
whole processes (a fresh interpreter each, page cache warm), median of ``--runs``, for one APE with
SE(3) alignment, and the ratio (goal: ddr-replay at least 1.5x faster). evo is GPL-3.0: it is never
a dependency; install it in a separate environment and pass its bin folder (or have evo_ape on PATH).
"""

from __future__ import annotations

import argparse
import io
import json
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import numpy as np
from processes import ddr_replay, median_s

SETTINGS = [
    ("ape", []),
    ("ape", ["-a"]),
    ("ape", ["-a", "-s"]),
    ("ape", ["-s"]),
    ("ape", ["--align_origin"]),
    ("ape", ["-a", "--n_to_align", "100"]),
    ("ape", ["-a", "-r", "full"]),
    ("ape", ["-a", "-r", "angle_deg"]),
    ("ape", ["-r", "rot_part", "--t_max_diff", "0.005"]),
    ("ape", ["-a", "--project_to_plane", "xy"]),
    ("ape", ["-a", "--t_offset", "0.004"]),
    ("ape", ["--t_start", "1700000020", "--t_end", "1700000080"]),
    ("rpe", []),
    ("rpe", ["--delta", "1", "--delta_unit", "m"]),
    ("rpe", ["--delta", "10", "-a", "-s"]),
    ("rpe", ["--delta", "15", "--delta_unit", "d", "-r", "angle_deg"]),
    ("rpe", ["--delta", "0.5", "--delta_unit", "m", "--all_pairs"]),
    ("rpe", ["--delta", "4", "--pairs_from_reference"]),
]


def write_log(path: Path) -> tuple[Path, str, str]:
    from ddr_replay import geometry
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.writer import LogWriter

    t0 = 1_700_000_000_000_000_000
    rng = np.random.default_rng(7)
    with LogWriter(path, storage="mcap-file") as w:
        f = MessageFactory(w.ts)
        for i in range(6000):  # /odom 50 Hz, 120 s
            t = t0 + i * 20_000_000
            s = i / 50.0
            yaw = 0.3 * s + np.pi / 2 + 0.02 * np.sin(s)
            p = (2.0 * np.cos(0.3 * s) * (1 + 0.001 * s), 2.0 * np.sin(0.3 * s), 0.002 * s)
            q = geometry.from_rpy(0.01 * np.sin(s), 0.01 * np.cos(s), yaw)
            w.write("/odom", t + 500_000, f.odometry(t, position=p, orientation=tuple(q)))
        for i in range(2000):  # /ground_truth 20 Hz with stamps that jitter by a few ms
            t = t0 + i * 50_000_000 + int(rng.normal(0, 2e6))
            s = (t - t0) / 1e9
            p = (2.0 * np.cos(0.3 * s), 2.0 * np.sin(0.3 * s), 0.0)
            w.write(
                "/ground_truth",
                t + 800_000,
                f.pose_stamped(t, p, tuple(geometry.from_rpy(0, 0, 0.3 * s + np.pi / 2)), frame_id="odom"),
            )
    return path, "/ground_truth", "/odom"


def ours(metric: str, log: Path, ref: str, est: str, flags: list[str]) -> dict:
    flags = [f.replace("_", "-") if f.startswith("--") else f for f in flags]
    out = subprocess.run(
        [*DDR, metric, str(log), ref, est, *flags, "--json"], check=True, capture_output=True, text=True
    )
    return json.loads(out.stdout)


def theirs(evo_bin: Path, metric: str, log: Path, ref: str, est: str, flags: list[str]) -> tuple[dict, int]:
    with tempfile.TemporaryDirectory() as tmp:
        zipped = Path(tmp) / "r.zip"
        subprocess.run(
            [
                str(evo_bin / f"evo_{metric}"),
                "mcap",
                str(log),
                ref,
                est,
                *flags,
                "--save_results",
                str(zipped),
                "--no_warnings",
            ],
            check=True,
            capture_output=True,
        )
        with zipfile.ZipFile(zipped) as z:
            return json.loads(z.read("stats.json")), int(np.load(io.BytesIO(z.read("error_array.npy"))).size)


DDR = ddr_replay()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--evo-bin", type=Path, default=None, help="folder with evo_ape and evo_rpe")
    ap.add_argument("--log", nargs=3, metavar=("PATH", "REF", "EST"), default=None)
    args = ap.parse_args()
    found = shutil.which("evo_ape")
    evo_bin = args.evo_bin or (Path(found).parent if found else None)
    with tempfile.TemporaryDirectory() as tmp:
        log, ref, est = (Path(args.log[0]), args.log[1], args.log[2]) if args.log else write_log(Path(tmp) / "nav.mcap")
        if evo_bin is None:
            print("evo is not installed: only ddr-replay's numbers and time")
        worst = 0.0
        for metric, flags in SETTINGS:
            mine = ours(metric, log, ref, est, flags)
            line = f"{metric} {' '.join(flags):38s} ddr-replay rmse {mine['rmse']:.9g} pairs {mine['pairs']:5d}"
            if evo_bin is not None:
                stats, n = theirs(evo_bin, metric, log, ref, est, flags)
                rel = abs(mine["rmse"] - stats["rmse"]) / abs(stats["rmse"])
                worst = max(worst, rel)
                differ = "" if n == mine["pairs"] else " PAIRS DIFFER"
                line += f" | evo rmse {stats['rmse']:.9g} pairs {n:5d} | rel. diff {rel:.1e}{differ}"
            print(line)
        if evo_bin is not None:
            print(f"largest relative rmse difference: {worst:.1e} (goal < 1e-6)")
        cmd = [*DDR, "ape", str(log), ref, est, "-a"]
        t_ours = median_s(cmd, args.runs)
        print(f"ddr-replay ape -a, whole process: {t_ours:.3f} s (median of {args.runs})")
        if evo_bin is not None:
            t_evo = median_s([str(evo_bin / "evo_ape"), "mcap", str(log), ref, est, "-a"], args.runs)
            print(
                f"evo_ape mcap -a, whole process:   {t_evo:.3f} s (median of {args.runs}); "
                f"ddr-replay is {t_evo / t_ours:.2f}x faster (goal >= 1.5x)"
            )


if __name__ == "__main__":
    main()
