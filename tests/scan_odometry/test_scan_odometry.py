"""Scan odometry: synthetic rooms with known trajectories, bad beams, dropped scans, a rotated laser,
the real drive_square log, and the scan-odom command."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from cli.main import app
from ddr_replay.logs import open_log
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.scans import read_scans
from ddr_replay.logs.typesys import writer_typestore
from ddr_replay.logs.writer import LogWriter
from ddr_replay.scan_odometry import ScanOdometryConfig, scan_odometry
from ddr_replay.scan_odometry.odometry import between
from ddr_replay.simulation.lidar import LidarModel, scan_messages, simulate_scans
from tests.scan_odometry.rooms import relative, room, scans_of, trajectory

# the shared real logs beside the project (../shared/data), as tests/conftest.py finds them
DRIVE_SQUARE = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "comprobo24" / "drive_square"
needs_drive_square = pytest.mark.skipif(
    not DRIVE_SQUARE.exists(), reason="../shared/data is absent (real logs are not part of the project)"
)
runner = CliRunner()


def errors(result, t_ns, poses):
    """(position errors (k,), yaw errors (k,)) of the odometry against the truth relative to its start."""
    truth = relative(poses)
    o = result.odometry
    i = np.searchsorted(t_ns, o.t_ns)
    pos = np.hypot(*(o.position[:, :2] - truth[i, :2]).T)
    yaw = np.abs((o.yaw_rad - truth[i, 2] + math.pi) % (2 * math.pi) - math.pi)
    return pos, yaw


def test_straight_line_in_a_room():
    t_ns, poses, scans = scans_of("straight", 8)
    res = scan_odometry(scans)
    pos, yaw = errors(res, t_ns, poses)
    assert res.matched == len(scans) - 1 and res.failed == 0
    assert pos.max() < 0.02 and yaw.max() < 0.01
    assert res.path_length_m == pytest.approx(np.hypot(*np.diff(poses[:, :2], axis=0).T).sum(), rel=0.03)
    assert res.odometry.linear_velocity[5:, 0] == pytest.approx(0.3, abs=0.05)  # body-frame speed
    assert res.odometry.frame_id[0] == "odom" and res.odometry.child_frame_id[0] == "base_link"


def test_turning_in_place():
    t_ns, poses, scans = scans_of("turn", 8)  # 6.4 rad in 8 s
    res = scan_odometry(scans)
    pos, yaw = errors(res, t_ns, poses)
    assert res.failed == 0
    assert pos.max() < 0.02 and yaw.max() < 0.02
    assert np.unwrap(res.odometry.yaw_rad)[-1] == pytest.approx(0.8 * (t_ns[-1] - t_ns[0]) / 1e9, abs=0.03)


def test_loop_ape_within_half_a_percent_of_the_distance():
    t_ns, poses, scans = scans_of("loop", 40)
    res = scan_odometry(scans)
    pos, _yaw = errors(res, t_ns, poses)
    distance = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    assert np.sqrt(np.mean(pos**2)) <= 0.005 * distance


def test_scan_to_scan_drifts_where_the_local_map_does_not():
    # map_scans=1 registers each scan to the one before (RF2O's way): errors add up along the path,
    # about half a percent of the distance here, where the local map holds them to millimetres
    t_ns, poses, scans = scans_of("loop", 40)
    mapped = scan_odometry(scans)
    chained = scan_odometry(scans, config=ScanOdometryConfig(map_scans=1))
    distance = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    rmse = [float(np.sqrt(np.mean(errors(r, t_ns, poses)[0] ** 2))) for r in (mapped, chained)]
    assert chained.matched == mapped.matched == len(scans) - 1
    assert rmse[1] > 5 * rmse[0]
    assert 0.001 * distance < rmse[1] < 0.02 * distance


def test_corridor_covariance_is_large_along_the_corridor():
    _t, _p, scans = scans_of("corridor", 6)
    res = scan_odometry(scans)
    cov = res.odometry.pose_covariance[5:]
    var_along, var_across = cov[:, 0, 0], cov[:, 1, 1]
    assert res.degenerate > 0
    assert np.all(var_along > 100 * var_across)
    assert np.median(var_along) > 1.0  # metres squared: "not known"
    # in a room both directions are constrained, to millimetres
    _t, _p, room_scans = scans_of("straight", 4)
    c = scan_odometry(room_scans).odometry.pose_covariance[5:]
    assert np.sqrt(c[:, 0, 0]).max() < 0.01 and np.sqrt(c[:, 1, 1]).max() < 0.01


def test_invalid_ranges_are_left_out():
    t_ns, poses, scans = scans_of("straight", 5)
    r = scans.ranges.copy()
    r[:, 0:20] = np.nan
    r[:, 20:40] = np.inf
    r[:, 40:60] = 0.01  # below range_min
    r[:, 60:80] = 50.0  # beyond range_max
    r[:, 80:90] = -1.0
    bad = dataclasses.replace(scans, ranges=r)
    res = scan_odometry(bad)
    pos, yaw = errors(res, t_ns, poses)
    assert res.invalid_beams >= len(scans) * 90
    assert res.failed == 0 and pos.max() < 0.02 and yaw.max() < 0.01


def test_a_scan_with_too_few_beams_is_skipped():
    _t_ns, _poses, scans = scans_of("straight", 4)
    r = scans.ranges.copy()
    r[10] = np.inf
    res = scan_odometry(dataclasses.replace(scans, ranges=r))
    assert res.skipped == 1 and len(res.odometry) == len(scans) - 1


def test_dropped_scans_are_bridged():
    t_ns, poses, scans = scans_of("loop", 20)
    keep = np.ones(len(scans), bool)
    keep[[30, 31, 70, 100, 101, 102]] = False  # up to three scans in a row lost
    res = scan_odometry(scans.select(keep))
    pos, _yaw = errors(res, t_ns, poses)
    assert res.gaps == 3 and res.failed == 0
    assert pos.max() < 0.03


def test_rotated_offset_and_upside_down_laser_gives_base_motion():
    t_ns, poses = trajectory("loop", 20)
    for model in (
        LidarModel(mount=(0.2, -0.1, math.pi / 2), rate_hz=7.7),
        LidarModel(mount=(-0.1, 0.05, math.pi), upside_down=True, rate_hz=7.7),
    ):
        scans = simulate_scans(room(), t_ns, poses, model, seed=3)
        res = scan_odometry(scans, mount=model.mount_transform())
        pos, yaw = errors(res, t_ns, poses)
        assert pos.max() < 0.03 and yaw.max() < 0.02
        # without the mounting, the laser's own motion is not the base's
        wrong = scan_odometry(scans)
        assert errors(wrong, t_ns, poses)[0].max() > 0.1


def _write_scan_log(path: Path, *, static: bool = True) -> tuple[np.ndarray, np.ndarray]:
    t_ns, poses = trajectory("loop", 12)
    model = LidarModel(mount=(0.1, 0.0, math.pi), frame_id="laser_link", rate_hz=7.7)
    scans = simulate_scans(room(), t_ns, poses, model, seed=5)
    f = MessageFactory(writer_typestore())
    with LogWriter(path, storage="mcap") as w:
        if static:
            t, q = model.mount_transform()
            w.write(
                "/tf_static",
                int(t_ns[0]),
                f.tf_message([f.transform_stamped(int(t_ns[0]), "base_link", "laser_link", t, q)]),
                "tf2_msgs/msg/TFMessage",
            )
        for t, msg in scan_messages(f, scans):
            w.write("/scan", t, msg, "sensor_msgs/msg/LaserScan")
        for t, p in zip(t_ns, poses, strict=True):
            w.write("/odom", int(t), f.odometry_2d(int(t), p[0], p[1], p[2], 0.0, 0.0), "nav_msgs/msg/Odometry")
    return t_ns, poses


def test_laser_scan_reads_as_scan_samples(tmp_path):
    _write_scan_log(tmp_path / "log")
    with open_log(tmp_path / "log") as log:
        scans = read_scans(log, "/scan")
    assert scans.ranges.shape == (len(scans), 360) and scans.beams[0] == 360
    assert scans.frame_id[0] == "laser_link" and scans.range_max[0] == pytest.approx(12.0)


def test_cli_json_and_outputs(tmp_path):
    _t_ns, poses = _write_scan_log(tmp_path / "log")
    out = tmp_path / "traj.tum"
    r = runner.invoke(
        app, ["scan-odom", str(tmp_path / "log"), "-o", str(out), "--json", "--write-log", str(tmp_path / "with")]
    )
    assert r.exit_code == 0, r.output
    s = json.loads(r.stdout)
    for key in ("topic", "scans", "matched", "path_length_m", "elapsed_s"):
        assert key in s
    assert s["topic"] == "/scan" and s["matched"] == s["scans"] - 1
    assert s["warnings"] == []  # a well-constrained synthetic room: nothing to warn of
    distance = np.hypot(*np.diff(poses[:, :2], axis=0).T).sum()
    assert s["path_length_m"] == pytest.approx(distance, rel=0.02)
    assert len(out.read_text().splitlines()) == s["scans"]
    with open_log(tmp_path / "with") as log:
        assert log.msgtype("/odom_scan") == "nav_msgs/msg/Odometry" and len(log.read("/odom_scan")) == s["scans"]
    # the output exists: exit 2 without --force, 0 with it
    again = runner.invoke(app, ["scan-odom", str(tmp_path / "log"), "-o", str(out)])
    assert again.exit_code == 2
    assert (
        runner.invoke(app, ["scan-odom", str(tmp_path / "log"), "-o", str(out), "--force", "--format", "csv"]).exit_code
        == 0
    )
    assert "t_ns" in out.read_text().splitlines()[0]


def test_cli_errors_exit_2(tmp_path):
    _write_scan_log(tmp_path / "log", static=False)
    out = tmp_path / "t.tum"
    assert runner.invoke(app, ["scan-odom", str(tmp_path / "log"), "-o", str(out), "--scan", "/nope"]).exit_code == 2
    assert runner.invoke(app, ["scan-odom", str(tmp_path / "log"), "-o", str(out), "--scan", "/odom"]).exit_code == 2
    assert runner.invoke(app, ["scan-odom", str(tmp_path / "log"), "-o", str(out), "--format", "xml"]).exit_code == 2
    for bad in ("-1", "1001", "1.5"):
        r = runner.invoke(app, ["scan-odom", str(tmp_path / "log"), "-o", str(out), "--map-scans", bad])
        assert r.exit_code == 2 and "--map-scans" in r.output
    missing_tf = runner.invoke(app, ["scan-odom", str(tmp_path / "log"), "-o", str(out)])
    assert missing_tf.exit_code == 2 and "--static-tf" in missing_tf.output
    given = runner.invoke(
        app,
        [
            "scan-odom",
            str(tmp_path / "log"),
            "-o",
            str(out),
            "--static-tf",
            f"base_link laser_link 0.1 0 0 0 0 {math.pi}",
        ],
    )
    assert given.exit_code == 0, given.output
    assert not (tmp_path / "nothing.tum").exists()


@needs_drive_square
def test_drive_square_heading_follows_odom():
    from ddr_replay.pipeline.scanning import derive

    with open_log(DRIVE_SQUARE) as log:
        res, topic = derive(log)
        odom = log.read("/odom")
    assert topic == "/scan" and res.scans == 185 and res.failed <= 2
    turned = np.unwrap(odom.yaw_rad)[-1] - odom.yaw_rad[0]
    assert np.unwrap(res.odometry.yaw_rad)[-1] == pytest.approx(turned, abs=0.2)


@needs_drive_square
@pytest.mark.xfail(
    strict=True,
    reason="issue 17's goal not reached: the scans' path is ~2x /odom's (7.0 m vs 3.57 m), and all of "
    "the excess is where /odom turns in place or rests (scans 3.52 m, /odom 0.03 m; while driving 3.49 vs "
    "3.53 m, benchmarks/scan_odom.py). Single-scan registration in those turns, scan to scan, moves 2.5-2.8 cm "
    "(median) where /odom moves < 1 cm, whatever the deskew, mount, angle scale, range offset or a "
    "correlative search; the Hessian says 2-3 mm (the self-check: 8x too confident)",
)
def test_drive_square_path_length_within_15_percent_of_odom():
    from ddr_replay.pipeline.scanning import derive

    with open_log(DRIVE_SQUARE) as log:
        res, _topic = derive(log)
        odom = log.read("/odom")
    length = np.hypot(*np.diff(odom.position[:, :2], axis=0).T).sum()
    assert res.path_length_m == pytest.approx(length, rel=0.15)


def test_covariance_is_consistent_in_the_room():
    """The registration covariance against the truth: the step errors' NEES is near its 3 dof, and the
    self-check (the poses' scatter about a smooth motion) finds nothing to scale."""
    t_ns, poses, scans = scans_of("loop", 40)
    res = scan_odometry(scans)
    od = res.odometry
    est = np.column_stack([od.position[:, :2], np.unwrap(od.yaw_rad)])
    truth = poses[np.searchsorted(t_ns, od.t_ns)]
    rel = np.array([between(truth[0], p) for p in truth])
    rel[:, 2] = np.unwrap(rel[:, 2])
    C = od.pose_covariance[:, [0, 1, 5]][:, :, [0, 1, 5]]
    e = np.diff(est, axis=0) - np.diff(rel, axis=0)
    nees = np.einsum("ni,ni->n", e, np.linalg.solve(C[1:] + C[:-1], e[:, :, None])[:, :, 0])[3:]
    assert 1.0 <= nees.mean() <= 6.0
    assert res.covariance_scale < 1.5


@needs_drive_square
def test_drive_square_covariance_is_found_over_confident_and_not_fused():
    from ddr_replay.logs.roles import RoleMap
    from ddr_replay.pipeline.scanning import MAX_COVARIANCE_SCALE, derive, lidar_from_scans

    with open_log(DRIVE_SQUARE) as log:
        res, _topic = derive(log)
        assert res.covariance_scale > MAX_COVARIANCE_SCALE

        class _Cfg:
            sensors = (type("S", (), {"topic": "role:lidar_odom"})(),)
            base_link_frame, world = "base_link", "odom"

        _roles, extra, info = lidar_from_scans(log, _Cfg(), RoleMap({}, {}))
    assert extra == {} and info["fused"] is False and "NOT fused" in info["note"]


@needs_drive_square
def test_scan_odom_warns_where_ekf_and_run_would_not_fuse(tmp_path):
    """The Neato's square (path 7.0 m against /odom's 3.6 m): scan-odom writes the trajectory and
    says, on stderr and in --json, that it is not to be trusted (exit 0: it did what was asked)."""
    r = runner.invoke(app, ["-q", "scan-odom", str(DRIVE_SQUARE), "-o", str(tmp_path / "t.tum")])
    assert r.exit_code == 0, r.output
    warning = [ln for ln in r.stderr.splitlines() if ln.startswith("ddr-replay: warning: /scan:")]
    assert len(warning) == 1 and "ekf and run would not fuse it" in warning[0]
    j = runner.invoke(app, ["scan-odom", str(DRIVE_SQUARE), "-o", str(tmp_path / "u.tum"), "--json"])
    assert len(json.loads(j.stdout)["warnings"]) == 1
    assert [ln for ln in j.stderr.splitlines() if ln.startswith("ddr-replay: warning: /scan:")] == warning  # as ekf
