"""ddr-replay tune: quality against the issue's goals, and throughput against one process per trial.

1. APE: the paper preset on create3_intelligent_smooth, a 27-point grid over Q(vx), Q(vyaw) and the
   visual-odometry covariance scale (the baseline), and `tune --objective ape` with 200 trials; the
   tuned configuration on a hold-out log it never saw.
2. Throughput: trials per minute of tune (2 workers, the 60-s log), median of 3 runs, against
   `ddr-replay ekf` run once per trial as a whole process (median of 3), with the ratio.
3. Without ground truth: `tune --objective nis` (and nll) on every circle sample log (create3_*,
   bumperbot_*); their fused APE (ground truth used only to check, never to choose) before and after,
   on the log and on a hold-out (create3_intelligent_rugged; for itself create3_intelligent_smooth).

    python benchmarks/tune_quality.py [--quick] [--innovations-only]
"""

from __future__ import annotations

import itertools
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SMOOTH = ROOT / "sample_logs/create3_intelligent_smooth"
RUGGED = ROOT / "sample_logs/create3_intelligent_rugged"
NIS_LOGS = [
    SMOOTH,
    RUGGED,
    *(
        ROOT / "sample_logs" / n
        for n in (
            "create3_fbl_smooth",
            "create3_fbl_rugged",
            "create3_fbl_soft.mcap",
            "create3_intelligent_soft.mcap",
            "bumperbot_intelligent_rugged",
            "create3_intelligent_vo_failure",
        )
    ),
]


def grid_baseline() -> float:
    from ddr_replay.pipeline.trials import PreparedLog
    from ddr_replay.scenario.loader import load_ekf_config
    from ddr_replay.scenario.native import with_ekf_changes

    log = PreparedLog.open(SMOOTH)
    base = load_ekf_config(preset="paper")
    best = min(
        log.measure(
            with_ekf_changes(base, {"process_noise.vx": qv, "process_noise.vyaw": qw, "sensor.vo.covariance_scale": s}),
            ["ape"],
        )["ape"]
        for qv, qw, s in itertools.product([0.005, 0.05, 0.5], [0.005, 0.05, 0.5], [0.1, 1.0, 10.0])
    )
    log.close()
    return best


def tune(logs, objective, trials, holdout=(), workers=2, seed=0, measure=()):
    """tune's summary; ``measure``: objectives to evaluate, on the first log, at the starting and the
    tuned configuration (added as ``measured``: {"before": {...}, "after": {...}})."""
    from ddr_replay.pipeline import tune as run_tune
    from ddr_replay.pipeline.trials import PreparedLog
    from ddr_replay.scenario.loader import load_ekf_config

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "out"
        s = run_tune(logs, out, objective=objective, trials=trials, seed=seed, workers=workers, holdout=holdout)
        if measure:
            log = PreparedLog.open(logs[0])
            start = load_ekf_config(preset="paper")  # the sample logs' scenarios name the paper preset
            tuned = load_ekf_config(out / "tuned_native.yaml")
            ask = [*measure, objective]
            s["measured"] = {"before": log.measure(start, ask), "after": log.measure(tuned, ask)}
            log.close()
            assert s["measured"]["before"][objective] == s["train"][0]["before"][objective], "not tune's start"
        return s


def per_trial_process(n: int = 3) -> float:
    times = []
    for _ in range(n):
        start = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "cli.main", "-q", "ekf", str(SMOOTH), "--preset", "paper"],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def apes_and_rates(trials: int, quick: bool) -> None:
    grid = grid_baseline()
    unseen = sorted(p for p in (ROOT / "sample_logs").iterdir() if p.name.startswith(("create3", "bumperbot")))
    unseen = [p for p in unseen if p != SMOOTH]
    s = tune([SMOOTH], "ape", trials, holdout=unseen, measure=("nis",))
    print(
        f"APE  paper preset {s['before']:.4f} m; best of the 27-point grid {grid:.4f} m; tuned ({trials} trials) "
        f"{s['after']:.4f} m (ratio to the grid {s['after'] / grid:.2f})"
    )
    nis_before, nis_after = s["measured"]["before"]["nis"], s["measured"]["after"]["nis"]
    print(
        f"     the nis objective (0: consistent) at the paper preset {nis_before:.3f}, at this APE-best "
        f"configuration {nis_after:.3f}" + (" (less consistent)" if nis_after > nis_before else "")
    )
    better = 0
    for h in s["holdout"]:  # every other sample log, never used to choose
        b, a = h["before"]["ape"], h["after"]["ape"]
        better += a < b
        print(f"     hold-out {Path(h['log']).name}: {b:.4f} -> {a:.4f} m{'' if a < b else ' (worse)'}")
    print(f"     the tuned configuration beats the defaults on {better} of the {len(unseen)} logs it never saw")
    rates = [tune([SMOOTH], "ape", 100 if not quick else 40)["trials_per_minute"] for _ in range(3)]
    proc_s = per_trial_process()
    rate = statistics.median(rates)
    print(
        f"RATE tune {rate:.0f} trials/min (median of {rates}); one process per trial {60 / proc_s:.0f} trials/min "
        f"({proc_s:.2f} s each); ratio {rate / (60 / proc_s):.1f}x"
    )


def main() -> None:
    quick = "--quick" in sys.argv
    trials = 60 if quick else 200
    if "--innovations-only" not in sys.argv:
        apes_and_rates(trials, quick)
    failed = []
    for objective in ("nis", "nll"):
        for log in NIS_LOGS:
            other = RUGGED if log != RUGGED else SMOOTH
            r = tune([log], objective, 100 if not quick else 30, holdout=[other])
            t, o = r["train"][0], r["holdout"][0]
            print(
                f"{objective.upper():4} {log.name}: {objective} {r['before']:.4f} -> {r['after']:.4f}; fused APE "
                f"{t['before']['ape']:.4f} -> {t['after']['ape']:.4f} m; hold-out {other.name} "
                f"{o['before']['ape']:.4f} -> {o['after']['ape']:.4f} m",
                flush=True,
            )
            if t["after"]["ape"] >= t["before"]["ape"] or o["after"]["ape"] >= o["before"]["ape"]:
                failed.append(f"{objective} {log.name}")
    print("not lowered on the log or its hold-out: " + (", ".join(failed) or "none"))


if __name__ == "__main__":
    main()
