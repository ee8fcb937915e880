"""`ddr-replay sync`: how well injected delays are recovered, what `run --sync` does to the fused APE,
and how long `sync` takes on a 10-minute log (whole process).

    python benchmarks/sync_accuracy.py [--dir DIR] [--seeds 3] [--skip-speed] [--phases N]

1. Accuracy: the sample log ``create3_figure8_delayed`` (IMU 30 ms, lidar odometry 50 ms late) and
   ``--seeds`` more simulated figure-eight runs (90 s, delays drawn per seed): error of the recovered
   offset per topic. Goals: within 1 ms for the 100 Hz IMU, 3 ms for the pose-only lidar odometry (7.7 Hz,
   registered from the scans).
2. Fused APE: `run` on the delayed sample log with and without `--sync`, next to `run` on its
   undelayed twin (same seed, no delays: the same motion). Goal: `run --sync` within 1 % of the twin.
   Beside it the timing floor: the twin's own fused APE with one topic moved by +-1 standard error of
   sync's offset, the spread that offsets of that precision cannot avoid; with ``--phases N``, the
   same at N points where no two sensors share a stamp.
3. Speed: `ddr-replay sync LOG --json` on a 10-minute figure eight, whole process, cold (a new
   process each time), median of 5, next to `ddr-replay info LOG --json` (one pass over the same log)
   as the baseline; prints the ratio. Goal: under 2 s.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import tempfile
from pathlib import Path

from processes import ddr_replay, median_s
from samples import sample_config

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_logs" / "create3_figure8_delayed"
CLI = ddr_replay()  # the installed command, as a user runs it


def simulated(path: Path, *, seed: int, duration: float, delays: tuple = ()) -> Path:
    import dataclasses

    from ddr_replay.simulation import simulate

    if not path.exists():
        # the delayed sample log's room, lidar and sensor suite, with this run's seed, length and delays
        base = sample_config("create3_figure8_delayed")
        simulate(dataclasses.replace(base, duration_s=duration, seed=seed, delays=delays), path)
    return path


def accuracy(path: Path, truth: dict[str, float]) -> list[tuple[str, float, float | None, float | None]]:
    from ddr_replay.pipeline.syncing import sync

    rows = {r["topic"]: r for r in sync(path)["topics"]}
    return [(topic, d, rows[topic]["offset_s"], rows[topic]["std_s"]) for topic, d in truth.items()]


def fused_ape(log: Path, out: Path, *extra: str) -> float:
    subprocess.run(
        [*CLI, "-q", "run", str(log), "-o", str(out), "--no-recording", "--no-figures", "--force", *extra],
        check=True,
        cwd=ROOT,
    )
    return json.loads((out / "metrics.json").read_text())["estimation"]["sources"]["fused"]["ape_translation_rmse"]


def timing_floor(twin: Path, work: Path, rows: dict, *use: str) -> dict[tuple[float, ...], float]:
    """The twin's fused APE with the topics sync applies offsets to moved by +-1 standard error of
    the offset sync finds for each on the delayed sample log (every combination of signs): how much
    the fused APE moves for timing errors that small. (The paper preset's process noise, 0.05 on every
    state per second, outweighs every velocity measurement's variance within microseconds, so the
    fused state follows the latest measurement, and which one is latest is decided at
    sub-millisecond scale; at the simulator's shared millisecond stamps robot_localization's order
    of equal stamps decides.) ``rows``: sync's rows of the sample log by topic; ``use``: more options
    of each run (the EKF configuration)."""
    from itertools import product

    stds = [rows[t]["std_s"] for t in FLOOR_TOPICS]
    out = {}
    for signs in product((-1, 1), repeat=len(FLOOR_TOPICS)):
        shifts = tuple(sign * std for sign, std in zip(signs, stds, strict=True))
        extra = [a for t, d in zip(FLOOR_TOPICS, shifts, strict=True) for a in ("--time-offset", f"{t}={d:.6f}")]
        out[shifts] = fused_ape(twin, work / "run_floor", *use, *extra)
    return out


FLOOR_TOPICS = ("/imu", "/odom_rf2o", "/visual_odom")
AVERAGING = {"sensor.lidar.covariance_scale": 1000.0, "sensor.vo.covariance_scale": 1000.0}


def averaging(twin: Path, work: Path, found: dict) -> None:
    """Section 2 again with a filter that averages instead of following the latest measurement: the
    paper preset with the differential sources' (lidar and visual odometry) covariance scaled by 1000,
    which makes their velocities about as uncertain as differencing their pose noise warrants."""
    import yaml

    from ddr_replay.pipeline.syncing import observable_offsets
    from ddr_replay.scenario.native import to_native, with_ekf_changes
    from ddr_replay.scenario.presets import load_preset

    config = work / "averaging.yaml"
    config.write_text(yaml.safe_dump(to_native(with_ekf_changes(load_preset("paper"), AVERAGING)), sort_keys=False))
    use = ("--ekf-config", str(config))
    applied = dict(observable_offsets(found, skip=("/ground_truth",)))
    a_twin = fused_ape(twin, work / "avg_twin", *use)
    a_sync = fused_ape(SAMPLE, work / "avg_sync", *use, "--sync")
    without_vo = [a for t, d in applied.items() if t != "/visual_odom" for a in ("--time-offset", f"{t}={d:.6f}")]
    a_two = fused_ape(SAMPLE, work / "avg_two", *use, *without_vo)
    floor = timing_floor(twin, work, {r["topic"]: r for r in found["topics"]}, *use).values()
    print(
        "  with lidar and visual odometry covariance x1000 (a filter that averages): "
        f"twin {a_twin:.5f} m | run --sync {a_sync:.5f} m ({a_sync / a_twin - 1:+.1%}) | "
        f"sync's IMU and lidar offsets only {a_two:.5f} m ({a_two / a_twin - 1:+.1%}) | timing floor "
        f"{min(floor) / a_twin - 1:+.1%} .. {max(floor) / a_twin - 1:+.1%}"
    )


def out_of_phase(twin: Path, work: Path, found: dict, draws: int) -> None:
    """The timing floor away from the simulator's shared stamps: the twin with every fused topic moved
    by its own random phase (0.1-0.9 ms, no stamp shared), then the IMU and the lidar odometry moved
    further by the errors of sync's offsets on the delayed sample log (each alone, and both)."""
    import random

    rows = {r["topic"]: r for r in found["topics"]}
    err = {"/imu": rows["/imu"]["offset_s"] - 0.03, "/odom_rf2o": rows["/odom_rf2o"]["offset_s"] - 0.05}
    rng = random.Random(1)

    def moved(shifts: dict) -> float:
        extra = [a for t, d in shifts.items() for a in ("--time-offset", f"{t}={d:.6f}")]
        return fused_ape(twin, work / "run_phase", *extra)

    for k in range(draws):
        phase = {t: rng.uniform(1e-4, 9e-4) for t in ("/imu", "/odom", "/odom_rf2o", "/visual_odom")}
        a0 = moved(phase)
        cells = []
        for name, extra in (("IMU", ("/imu",)), ("lidar", ("/odom_rf2o",)), ("both", ("/imu", "/odom_rf2o"))):
            a = moved({t: d + (err[t] if t in extra else 0.0) for t, d in phase.items()})
            cells.append(f"{name} {a / a0 - 1:+.1%}")
        print(f"  out of phase, draw {k}: {a0:.5f} m; moved by sync's errors: " + ", ".join(cells))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dir", type=Path, default=None, help="keep the simulated logs here (default: a temporary folder)")
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--skip-speed", action="store_true")
    ap.add_argument("--phases", type=int, default=0, help="also the timing floor at N out-of-phase points")
    args = ap.parse_args()
    tmp = None if args.dir else tempfile.TemporaryDirectory()
    work = args.dir or Path(tmp.name)
    work.mkdir(parents=True, exist_ok=True)

    print("1. recovered offsets (error = estimate - injected; goal |error| <= 1 ms IMU, <= 3 ms lidar)")
    cases = [("sample create3_figure8_delayed", SAMPLE, {"/imu": 0.03, "/odom_rf2o": 0.05, "/visual_odom": 0.0})]
    for k in range(args.seeds):
        d = {"/imu": round(0.01 + 0.02 * k, 3), "/odom_rf2o": round(0.08 - 0.025 * k, 3), "/visual_odom": 0.0}
        delays = tuple((t, v) for t, v in d.items() if v)
        cases.append(
            (f"seed {30 + k}", simulated(work / f"f8_seed{30 + k}", seed=30 + k, duration=90.0, delays=delays), d)
        )
    worst = {"/imu": 0.0, "/odom_rf2o": 0.0}
    for name, path, truth in cases:
        for topic, d, est, std in accuracy(path, truth):
            if est is None:
                print(f"  {name:34s} {topic:12s} injected {d * 1000:6.1f} ms  NOT OBSERVABLE")
                worst[topic] = float("inf")
                continue
            err = est - d
            if topic in worst:
                worst[topic] = max(worst[topic], abs(err))
            print(
                f"  {name:34s} {topic:12s} injected {d * 1000:6.1f} ms  found {est * 1000:7.2f} +- {std * 1000:4.2f} ms"
                f"  error {err * 1000:+6.2f} ms"
            )
    print(
        f"  worst |error|: IMU {worst['/imu'] * 1000:.2f} ms (goal 1), lidar {worst['/odom_rf2o'] * 1000:.2f} ms "
        "(goal 3)"
    )

    print("2. fused APE (run; ground truth /ground_truth)")
    from ddr_replay.logs import open_log

    with open_log(SAMPLE) as log:
        sc = log.scenario
    twin = simulated(work / "f8_twin", seed=sc["seed"], duration=sc["duration_s"])
    a_twin = fused_ape(twin, work / "run_twin")
    a_raw = fused_ape(SAMPLE, work / "run_raw")
    a_sync = fused_ape(SAMPLE, work / "run_sync", "--sync")
    print(
        f"  undelayed twin {a_twin:.5f} m | delayed, plain run {a_raw:.5f} m ({a_raw / a_twin - 1:+.1%}) | "
        f"delayed, run --sync {a_sync:.5f} m ({a_sync / a_twin - 1:+.1%}; goal within 1 %)"
    )
    from ddr_replay.pipeline.syncing import sync

    found = sync(SAMPLE)
    floor = timing_floor(twin, work, {r["topic"]: r for r in found["topics"]})
    lo, hi = min(floor.values()), max(floor.values())
    print(
        f"  timing floor: the twin itself with {', '.join(FLOOR_TOPICS)} moved by +-1 standard error of sync's "
        f"offset (8 sign combinations): {lo:.5f} .. {hi:.5f} m ({lo / a_twin - 1:+.1%} .. {hi / a_twin - 1:+.1%}); "
        + ("run --sync lies inside it" if lo <= a_sync <= hi else "run --sync lies outside it")
    )
    for shifts, ape in floor.items():
        moved = ", ".join(f"{t} {d * 1e3:+.3f} ms" for t, d in zip(FLOOR_TOPICS, shifts, strict=True))
        print(f"    {moved}: {ape:.5f} m ({ape / a_twin - 1:+.1%})")
    averaging(twin, work, found)
    out_of_phase(twin, work, found, args.phases)

    if not args.skip_speed:
        print("3. speed on a 10-minute log (whole process, cold, median of 5)")
        long = simulated(work / "f8_600s", seed=40, duration=600.0, delays=(("/imu", 0.03), ("/odom_rf2o", 0.05)))
        base = median_s([*CLI, "-q", "info", str(long), "--json"], 5, cwd=ROOT)
        t_sync = median_s([*CLI, "-q", "sync", str(long), "--json"], 5, cwd=ROOT)
        print(
            f"  info --json (baseline) {base:.2f} s | sync --json {t_sync:.2f} s | ratio {t_sync / base:.2f} (goal: "
            "sync < 2 s)"
        )
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
