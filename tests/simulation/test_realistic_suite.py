"""The realistic sensor suite (simulate --room): a room, /scan ray-cast at the RPLIDAR's rate with
noise and dropouts, /odom_rf2o the scan odometry of those scans, wheel and visual odometry whose
errors grow with distance and rotation; room files and their one-line errors; the re-simulation of
a --room log. Without a room nothing changes (tests/test_sample_logs.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.errors import ConfigError
from ddr_replay.logs import open_log
from ddr_replay.logs.scans import read_scans
from ddr_replay.simulation import SimulationConfig, simulate
from ddr_replay.simulation.rooms import MAX_SEGMENTS, ROOMS, load_room
from ddr_replay.simulation.simulator import config_of_scenario


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    path = tmp_path_factory.mktemp("room") / "lab"
    pipeline.simulate(path, floor="rugged", duration_s=12.0, seed=4, room="lab")
    return path


def test_scan_at_the_rplidars_rate_with_noise_and_dropouts(lab):
    info = pipeline.info(lab)
    topics = {t["name"]: t for t in info["topics"]}
    assert topics["/scan"]["type"] == "sensor_msgs/msg/LaserScan"
    assert topics["/scan"]["rate_hz"] == pytest.approx(7.7, rel=0.01)
    assert topics["/odom_rf2o"]["rate_hz"] == pytest.approx(7.7, rel=0.02)
    scenario = info["scenario"]
    assert scenario["sensor_suite"] == "realistic" and scenario["room"]["name"] == "lab"
    assert scenario["sensor_models"]["lidar"]["beams"] == 360 and scenario["topics"]["scan"] == "/scan"
    with open_log(lab) as log:
        scans = read_scans(log, "/scan")
        static = log.transforms(static_only=True)
    assert set(scans.frame_id) == {"laser_frame"} and scans.ranges.shape[1] == 360
    assert scans.range_min[0] == pytest.approx(0.15) and scans.range_max[0] == 12.0
    r = scans.ranges
    finite = np.isfinite(r)
    assert 0.01 < 1.0 - finite.mean() < 0.02  # 1.5 % dropouts, published as inf
    assert r[finite].min() >= 0.15 and r[finite].max() <= 12.0
    assert np.all(r[finite] * 1024 == np.round(r[finite] * 1024))  # rounded to 1/1024 m
    k = list(static.child_frame_id).index("laser_frame")
    assert static.frame_id[k] == "base_link" and np.allclose(static.translation[k], (0.05, 0.0, 0.15))


def test_lidar_odometry_is_the_scan_odometry_of_the_scans(lab):
    from ddr_replay.pipeline.scanning import derive
    from ddr_replay.scan_odometry import ScanOdometryConfig

    with open_log(lab) as log:
        scans = read_scans(log, "/scan")
        rf2o = log.read("/odom_rf2o")
        gt = log.read("/ground_truth")
        recorded = log.scenario["sensor_models"]["scan_odometry"]
        assert recorded["map_scans"] == 1  # RF2O's way: each scan registered to the one before
        offline, _ = derive(log, config=ScanOdometryConfig.from_mapping(recorded, "scan_odometry"))
        mapped, _ = derive(log)  # scan-odom's default: KISS-ICP's local map of the whole room
    assert np.isin(rf2o.t_ns, scans.t_ns).all() and len(rf2o) >= len(scans) - 2  # stamped as its scan
    # the log's scans registered again (offline, from the log alone, as the scenario says) give the same track
    o = offline.odometry
    same = np.isin(o.t_ns, rf2o.t_ns)
    assert np.abs(o.position[same, :2] - rf2o.position[:, :2]).max() < 0.005
    # scan to scan drifts with distance and turns; against a map of the room the lidar localises
    i = np.searchsorted(gt.t_ns, rf2o.t_ns).clip(0, len(gt) - 1)
    drift = np.abs(rf2o.position[:, :2] - gt.position[i, :2]).max()
    m = mapped.odometry
    j = np.searchsorted(gt.t_ns, m.t_ns).clip(0, len(gt) - 1)
    localised = np.abs(m.position[:, :2] - gt.position[j, :2]).max()
    assert localised < 0.02 < drift < 0.2
    cov = rf2o.pose_covariance
    assert np.all(cov[:, 0, 0] >= 1e-6) and np.all(cov[:, 2, 2] == 1e6)


def test_wheel_odometry_runs_ahead_of_the_ground(lab):
    with open_log(lab) as log:
        ticks = log.read("/wheel_ticks")
        gt = log.read("/ground_truth")
    distance = np.sum(np.hypot(np.diff(gt.position[:, 0]), np.diff(gt.position[:, 1])))
    turns = 0.5 * (ticks.ticks_left[-1] + ticks.ticks_right[-1]) / 508.8
    # the wheels' 0.8 % scale error and their slip (about 1-2 % at these speeds and turn rates)
    assert 1.01 < turns * 2 * np.pi * 0.03575 / distance < 1.05


def test_resimulation_reproduces_the_logged_commands_of_a_room_log(lab):
    summary = pipeline.control(lab)
    err = summary["cmd_error"]
    assert summary["ticks"] == 241 and err["compared"] == 241
    assert err["v_max"] < 1e-9 and err["omega_max"] < 1e-9 and err["lag_s"] == 0.0


def test_the_scenario_reproduces_the_run(tmp_path):
    room = tmp_path / "room.yaml"
    room.write_text(
        "walls: [[-2.5, -1.5, 3.0, -1.5], [3.0, -1.5, 3.0, 3.0], [3.0, 3.0, -2.5, 3.0], [-2.5, 3.0, -2.5, -1.5]]\n"
        "boxes: [[2.2, 2.2, 0.5, 0.4, 0.3]]\n"
    )
    spec = load_room(str(room))
    assert spec.name == "room" and len(spec.walls) == 4 and spec.boxes == ((2.2, 2.2, 0.5, 0.4, 0.3),)
    a = tmp_path / "a.mcap"
    simulate(SimulationConfig(duration_s=3.0, seed=9, room=str(room)), a, storage="mcap-file")
    scenario = json.loads(json.dumps(pipeline.info(a)["scenario"]))
    cfg = config_of_scenario(scenario)
    assert cfg.room == spec
    b = tmp_path / "b.mcap"
    simulate(cfg, b, storage="mcap-file")
    assert a.read_bytes() == b.read_bytes()


def test_default_has_no_room_and_no_scan(tmp_path):
    summary = simulate(SimulationConfig(duration_s=1.0, seed=1), tmp_path / "log")
    assert "room" not in summary["scenario"] and "scan" not in summary["scenario"]["topics"]
    assert "/scan" not in {t["name"] for t in pipeline.info(tmp_path / "log")["topics"]}


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("walls: [[0, 0, 1, x]]\n", "walls[0] must be [4 numbers]"),
        ("walls: [[0, 0, 1, .inf]]\n", "numbers must be finite"),
        ("walls: " + json.dumps([[0, 0, 1, 1]] * (MAX_SEGMENTS + 1)) + "\n", "more than the 1000 allowed"),
        ("doors: []\n", "unknown key 'doors'"),
        ("boxes: [[1, 1, 0, 1, 0]]\n", "positive width and height"),
        # a wall across the circle (centre (0, 0.5), r = 0.5)
        (
            "walls: [[-3, -2, 3, -2], [3, -2, 3, 3], [3, 3, -3, 3], [-3, 3, -3, -2], [-1, 0.5, 1, 0.5]]\n",
            "the robot's path comes within 0.00 m of a wall",
        ),
        ("walls: [[-3, -2, 3, -2]]\n", "does not enclose the start"),
    ],
)
def test_room_file_errors_are_one_line(tmp_path, text, message):
    room = tmp_path / "bad.yaml"
    room.write_text(text)
    with pytest.raises(ConfigError) as err:
        simulate(SimulationConfig(duration_s=1.0, room=str(room)), tmp_path / "log")
    assert message in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "log").exists()


def test_built_in_rooms_hold_every_presets_path(tmp_path):
    from ddr_replay.simulation.simulator import controller_for, room_for

    for name in ROOMS:
        for preset in ("create3", "bumperbot"):
            for trajectory in ("circle", "figure8"):
                cfg = SimulationConfig(preset=preset, room=name, trajectory=trajectory)
                assert room_for(cfg, controller_for(cfg)) == ROOMS[name]
    with pytest.raises(ConfigError, match="choose one of lab, corridor, cluttered"):
        load_room("kitchen")


def test_visual_odometry_reinitialises_rigidly(tmp_path):
    """After a feature loss the visual odometry's map re-initialises elsewhere: the reported pose jumps
    by (0.35, -0.25, 0.3), and the motion after it is reported in the new map, rotated with it, so the
    robot still moves along its heading there (a differential drive does not move sideways)."""
    from ddr_replay.simulation.sensors import VoFailure

    path = tmp_path / "vo"
    simulate(SimulationConfig(duration_s=14.0, seed=5, room="lab", vo_failures=(VoFailure(5.0, 8.0),)), path)
    with open_log(path) as log:
        vo = log.read("/visual_odom")
        gt = log.read("/ground_truth")
    t = (vo.t_ns - gt.t_ns[0]) / 1e9
    assert not np.any((t > 5.0) & (t < 8.0))  # feature loss: no poses
    yaw = np.unwrap(2 * np.arctan2(vo.orientation[:, 2], vo.orientation[:, 3]))
    true_xy = np.column_stack([np.interp(vo.t_ns, gt.t_ns, gt.position[:, i]) for i in (0, 1)])
    true_yaw = np.interp(vo.t_ns, gt.t_ns, np.unwrap(2 * np.arctan2(gt.orientation[:, 2], gt.orientation[:, 3])))
    error = np.column_stack([vo.position[:, :2] - true_xy, yaw - true_yaw])
    before, after = np.flatnonzero(t < 5.0)[-1], np.flatnonzero(t >= 8.0)[0]
    # the jump, on top of what VO's turn and scale errors add over the 3 s gap (about 1 % of 1 rad, 1 m)
    assert error[after] - error[before] == pytest.approx([0.35, -0.25, 0.3], abs=0.03)
    # the direction of each step in the VO's own body frame: along its heading, before and after
    d = np.diff(vo.position[:, :2], axis=0)
    along = np.cos(yaw[:-1]) * d[:, 0] + np.sin(yaw[:-1]) * d[:, 1]
    across = -np.sin(yaw[:-1]) * d[:, 0] + np.cos(yaw[:-1]) * d[:, 1]
    moving = (t[:-1] > 9.0) & (np.hypot(d[:, 0], d[:, 1]) > 0.005)
    assert moving.sum() > 50
    assert abs(np.median(np.arctan2(across[moving], along[moving]))) < 0.05  # a sideways map: about -0.3
