"""Benchmark of `ddr-replay scan-odom`: accuracy in a synthetic room and on drive_square, speed as whole
processes (cold, median of 5) next to a plain per-scan numpy ICP (scan-to-scan, KD-tree, point-to-point).

    python benchmarks/scan_odom.py            # prints APE (% of distance), path lengths, speeds and the ratio
    python benchmarks/scan_odom.py --baseline LOG OUT.tum   # (what the baseline process runs)

The room (10 x 7 m, boxes, a pillar) and its trajectory are not those of the tests."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from processes import timed

ROOT = Path(__file__).resolve().parent.parent
DRIVE_SQUARE = ROOT.parent / "shared" / "data" / "comprobo24" / "drive_square"  # the shared real logs
CLI = [str(Path(sys.executable).parent / "ddr-replay")]
SECONDS = 180.0
RATE = 7.7


def make_log(path: Path) -> tuple[np.ndarray, np.ndarray]:
    from ddr_replay.logs.messages import MessageFactory
    from ddr_replay.logs.typesys import writer_typestore
    from ddr_replay.logs.writer import LogWriter
    from ddr_replay.simulation.lidar import LidarModel, Room, scan_messages, simulate_scans

    room = Room.of(
        Room.polygon([(0, 0), (10, 0), (10, 7), (4, 7), (4, 5.5), (0, 5.5)]),
        Room.box(2.0, 1.0, 2.6, 1.5),
        Room.box(7.0, 5.7, 8.2, 6.2),
        Room.box(6.0, 0.3, 6.3, 0.6),
        Room.box(8.5, 1.0, 9.0, 2.5),
    )
    n = int(SECONDS * RATE) + 1
    t = np.arange(n) / RATE
    s = 2 * math.pi * 2 * t / SECONDS  # two laps of a squashed loop, speed varying along it
    x = 5.0 + 3.2 * np.cos(s) + 0.3 * np.cos(3 * s)
    y = 3.0 + 1.8 * np.sin(s)
    yaw = np.unwrap(np.arctan2(np.gradient(y), np.gradient(x)))
    poses = np.column_stack([x, y, yaw])
    t_ns = 1_700_000_000_000_000_000 + np.round(t * 1e9).astype(np.int64)
    model = LidarModel(rate_hz=RATE, noise_std=0.01, dropout=0.02, mount=(0.05, 0.0, math.pi), frame_id="laser")
    scans = simulate_scans(room, t_ns, poses, model, seed=17)
    f = MessageFactory(writer_typestore())
    with LogWriter(path, storage="mcap") as w:
        tr, q = model.mount_transform()
        w.write(
            "/tf_static",
            int(t_ns[0]),
            f.tf_message([f.transform_stamped(int(t_ns[0]), "base_link", "laser", tr, q)]),
            "tf2_msgs/msg/TFMessage",
        )
        for tt, msg in scan_messages(f, scans):
            w.write("/scan", tt, msg, "sensor_msgs/msg/LaserScan")
    return t_ns, poses


def baseline(log_path: str, out: str) -> None:
    """Plain scan-to-scan point-to-point ICP with numpy and a KD-tree: no map, no prior, no kernel."""
    from scipy.spatial import cKDTree

    from ddr_replay import geometry
    from ddr_replay.logs import open_log
    from ddr_replay.logs.scans import read_scans
    from ddr_replay.logs.trajectory_files import write_tum
    from ddr_replay.pipeline.scanning import laser_mount
    from ddr_replay.scan_odometry.points import scan_points, valid_beams

    with open_log(log_path) as log:
        scans = read_scans(log, "/scan")
        mount = laser_mount(log, scans.frame_id[0], "base_link")
    valid = valid_beams(scans)
    pose = np.eye(3)
    out_t, out_p = [], []
    prev = None
    for i in range(len(scans)):
        pts = scan_points(scans, i, valid, mount)
        if prev is not None:
            tree = cKDTree(prev)
            T = np.eye(3)
            for _ in range(30):
                moved = pts @ T[:2, :2].T + T[:2, 2]
                d, j = tree.query(moved)
                keep = d < 0.3
                a, b = moved[keep], prev[j[keep]]
                ca, cb = a.mean(0), b.mean(0)
                U, _s, Vt = np.linalg.svd((a - ca).T @ (b - cb))
                R = Vt.T @ U.T
                if np.linalg.det(R) < 0:
                    Vt[1] *= -1
                    R = Vt.T @ U.T
                step = np.eye(3)
                step[:2, :2], step[:2, 2] = R, cb - R @ ca
                T = step @ T
                if np.linalg.norm(step[:2, 2]) < 1e-5:
                    break
            pose = pose @ T
        prev = pts
        out_t.append(int(scans.t_ns[i]))
        out_p.append((pose[0, 2], pose[1, 2], math.atan2(pose[1, 0], pose[0, 0])))
    p = np.array(out_p)
    q = geometry.from_rpy(np.zeros(len(p)), np.zeros(len(p)), p[:, 2])
    write_tum(Path(out), np.array(out_t, np.int64), np.column_stack([p[:, :2], np.zeros(len(p))]), q)


def phases(scan_tum: Path, odom) -> tuple[float, tuple[float, float], tuple[float, float]]:
    """Where the scans' path and /odom's differ: (the scans' stamp lag behind /odom (s), the path while
    /odom moves under 2 cm/s (turning in place, at rest) as (scans, odom), the same while it drives).
    The lag is the one that best matches the two headings' increments (a 0.02 s grid over +-1 s)."""
    tum = np.loadtxt(scan_tum)
    t, xy = tum[:, 0], tum[:, 1:3]
    yaw = np.unwrap(2 * np.arctan2(tum[:, 6], tum[:, 7]))
    to = (odom.t_ns - odom.t_ns[0]) / 1e9 + odom.t_ns[0] / 1e9
    oyaw = np.unwrap(odom.yaw_rad)
    lags = np.arange(-1.0, 1.0001, 0.02)
    cost = [np.sum((np.diff(np.interp(t - lag, to, oyaw)) - np.diff(yaw)) ** 2) for lag in lags]
    lag = float(lags[int(np.argmin(cost))])
    oxy = np.column_stack([np.interp(t - lag, to, odom.position[:, k]) for k in (0, 1)])
    step_s, step_o = np.hypot(*np.diff(xy, axis=0).T), np.hypot(*np.diff(oxy, axis=0).T)
    slow = step_o / np.diff(t) < 0.02
    return lag, (step_s[slow].sum(), step_o[slow].sum()), (step_s[~slow].sum(), step_o[~slow].sum())


def ape_pct(truth_tum: Path, est_tum: Path, distance: float) -> float:
    done = subprocess.run(
        [*CLI, "ape", str(truth_tum), str(est_tum), "--align-origin", "--json"],
        capture_output=True,
        text=True,
        check=True,
    )
    return 100.0 * json.loads(done.stdout)["rmse"] / distance


def main() -> None:
    from ddr_replay import geometry
    from ddr_replay.logs.trajectory_files import write_tum

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t_ns, poses = make_log(tmp / "room")
        truth = tmp / "truth.tum"
        write_tum(
            truth,
            t_ns,
            np.column_stack([poses[:, :2], np.zeros(len(poses))]),
            geometry.from_rpy(np.zeros(len(poses)), np.zeros(len(poses)), poses[:, 2]),
        )
        distance = float(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum())
        est = tmp / "est.tum"
        subprocess.run(
            [*CLI, "scan-odom", str(tmp / "room"), "-o", str(est)], check=True, capture_output=True
        )  # warm numba's cache
        ours_s, out = timed([*CLI, "scan-odom", str(tmp / "room"), "-o", str(est), "--force", "--json"], 5, cwd=ROOT)
        summary = json.loads(out)
        base = tmp / "base.tum"
        base_s, _ = timed([sys.executable, __file__, "--baseline", str(tmp / "room"), str(base)], 5, cwd=ROOT)
        print(f"synthetic room: {summary['scans']} scans, {SECONDS:.0f} s of log, {distance:.2f} m travelled")
        print(
            f"  scan-odom  APE (origin aligned) {ape_pct(truth, est, distance):.3f} % of distance; "
            f"process {ours_s:.2f} s = {SECONDS / ours_s:.0f}x real time (median of 5)"
        )
        print(
            f"  numpy ICP  APE (origin aligned) {ape_pct(truth, base, distance):.3f} % of distance; "
            f"process {base_s:.2f} s = {SECONDS / base_s:.0f}x real time"
        )
        print(f"  speed ratio scan-odom / numpy ICP: {base_s / ours_s:.2f}")
        if DRIVE_SQUARE.exists():
            from ddr_replay.logs import open_log

            ds_s, out = timed(
                [*CLI, "scan-odom", str(DRIVE_SQUARE), "-o", str(tmp / "ds.tum"), "--force", "--json"], 5, cwd=ROOT
            )
            s = json.loads(out)
            with open_log(DRIVE_SQUARE) as log:
                odom = log.read("/odom")
                duration = log.duration_s
            length = float(np.hypot(*np.diff(odom.position[:, :2], axis=0).T).sum())
            print(
                f"drive_square (real Neato log): scans path {s['path_length_m']:.3f} m vs /odom {length:.3f} m "
                f"({100 * (s['path_length_m'] / length - 1):+.1f} %); {s['matched']} of {s['scans']} matched; "
                f"process {ds_s:.2f} s = {duration / ds_s:.0f}x real time"
            )
            lag, slow, moving = phases(tmp / "ds.tum", odom)
            print(
                f"  the scans' stamps lag /odom by {lag:.2f} s; path while /odom turns in place or rests "
                f"(< 2 cm/s): scans {slow[0]:.2f} m, /odom {slow[1]:.2f} m; while it drives: scans "
                f"{moving[0]:.2f} m, /odom {moving[1]:.2f} m"
            )


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--baseline":
        baseline(sys.argv[2], sys.argv[3])
    else:
        main()
