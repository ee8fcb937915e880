"""The closed-loop simulator: determinism, ordinary logs, the plant's Create3 behaviour, and the
re-simulation reproducing its commands (docs/method.md section 10)."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import pipeline
from ddr_replay.logs import open_log
from ddr_replay.simulation import SimulationConfig, simulate
from ddr_replay.simulation.floors import FLOORS
from ddr_replay.simulation.plant import Plant
from ddr_replay.simulation.robots import ROBOTS
from ddr_replay.simulation.sensors import VoFailure


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("sim")
    out = {}
    for controller in ("fbl", "intelligent"):
        out[controller] = tmp / controller
        simulate(SimulationConfig(controller=controller, floor="rugged", duration_s=20.0, seed=5), out[controller])
    return out


@pytest.mark.parametrize("controller", ["fbl", "intelligent"])
def test_resimulation_reproduces_the_logged_commands(runs, controller):
    summary = pipeline.control(runs[controller])
    err = summary["cmd_error"]
    assert summary["ticks"] == 401 and err["compared"] == 401  # 20 s at 20 Hz, both ends
    assert err["v_max"] < 1e-9 and err["omega_max"] < 1e-9
    assert err["lag_s"] == 0.0
    assert summary["parameters"]["eta_v"] == (0.0 if controller == "fbl" else 0.8)


def test_another_learning_rate_commands_otherwise(runs):
    summary = pipeline.control(runs["intelligent"], etas=[0.0, 0.8])
    by_eta = {row["eta"]: row["cmd_error"]["v_max"] for row in summary["sweep"]}
    assert by_eta[0.8] < 1e-9 < by_eta[0.0]


def test_same_seed_same_bytes_other_seed_other_bytes(tmp_path):
    cfg = SimulationConfig(floor="smooth", duration_s=3.0, seed=7)
    a = simulate(cfg, tmp_path / "a.mcap", storage="mcap-file")
    b = simulate(cfg, tmp_path / "b.mcap", storage="mcap-file")
    c = simulate(SimulationConfig(floor="smooth", duration_s=3.0, seed=8), tmp_path / "c.mcap", storage="mcap-file")
    assert (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()
    assert (tmp_path / "a.mcap").read_bytes() != (tmp_path / "c.mcap").read_bytes()
    assert a["messages"] == b["messages"] == c["messages"]


@pytest.mark.parametrize(("storage", "name"), [("sqlite3", "log"), ("mcap", "log"), ("mcap-file", "log.mcap")])
def test_logs_are_ordinary(tmp_path, storage, name):
    path = tmp_path / name
    simulate(SimulationConfig(duration_s=3.0, seed=1), path, storage=storage)
    # rosbags and the mcap package open them with no help from this project (definitions embedded)
    from rosbags.highlevel import AnyReader

    with AnyReader([path]) as reader:
        counts = {}
        for conn, _t, data in reader.messages():
            reader.deserialize(data, conn.msgtype)
            counts[conn.topic] = counts.get(conn.topic, 0) + 1
    assert counts["/imu"] >= 399 and counts["/odom"] >= 80
    if storage != "sqlite3":
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        mcap_file = path if path.is_file() else next(path.glob("*.mcap"))
        with mcap_file.open("rb") as f:
            decoded = sum(
                1
                for _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                    topics=["/wheel_vels"]
                )
            )
        assert decoded == counts["/wheel_vels"]


def test_topics_types_and_rates_are_a_create3s(tmp_path):
    path = tmp_path / "log"
    simulate(SimulationConfig(duration_s=10.0, seed=2, floor="soft"), path)
    info = pipeline.info(path)
    topics = {t["name"]: t for t in info["topics"]}
    expected = {
        "/odom": ("nav_msgs/msg/Odometry", 20.0),
        "/imu": ("sensor_msgs/msg/Imu", 100.0),
        "/wheel_vels": ("irobot_create_msgs/msg/WheelVels", 62.5),
        "/wheel_ticks": ("irobot_create_msgs/msg/WheelTicks", 62.5),
        "/cmd_vel": ("geometry_msgs/msg/Twist", 20.0),
        "/tf": ("tf2_msgs/msg/TFMessage", 20.0),
        "/odom_rf2o": ("nav_msgs/msg/Odometry", 10.0),
        "/visual_odom": ("nav_msgs/msg/Odometry", 15.0),
    }
    for name, (msgtype, rate) in expected.items():
        assert topics[name]["type"] == msgtype
        assert topics[name]["rate_hz"] == pytest.approx(rate, rel=0.01)
    scenario = info["scenario"]
    ref = scenario["reference"]
    assert {"kind", "cx", "cy", "r", "omega", "t0_ns"} <= set(ref)
    assert (ref["kind"], ref["r"], ref["omega"]) == ("circle", 0.5, 0.5)
    assert ref["t0_ns"] == scenario["controller_start_ns"]
    assert (scenario["preset"], scenario["controller"], scenario["floor"], scenario["seed"]) == (
        "create3",
        "intelligent",
        "soft",
        2,
    )
    assert info["roles"]["ground_truth"] == "/ground_truth" and info["roles"]["lidar_odom"] == "/odom_rf2o"
    with open_log(path) as log:
        ticks = log.read("/wheel_ticks")
        gt = log.read("/ground_truth")
    # 508.8 ticks per wheel revolution: ticks agree with the distance driven
    distance = np.sum(np.hypot(np.diff(gt.position[:, 0]), np.diff(gt.position[:, 1])))
    turns = 0.5 * (ticks.ticks_left[-1] + ticks.ticks_right[-1]) / 508.8
    assert turns * 2 * np.pi * 0.03575 == pytest.approx(distance, rel=0.02)


def test_plant_limits_and_command_timeout():
    robot = ROBOTS["create3"]
    plant = Plant(robot, FLOORS["smooth"])
    plant.command(0.0, 5.0, 0.0)  # far beyond the 0.46 m/s maximum
    speeds = []
    for _ in range(2000):
        plant.step(0.001)
        speeds.append(plant.s.v)
    speeds = np.array(speeds)
    assert speeds.max() <= robot.max_speed + 1e-6
    # no faster than the 0.9 m/s^2 wheel acceleration limit (set-point slew), beyond the loop's lag
    assert np.max(np.diff(speeds)) / 0.001 <= robot.max_wheel_accel * 1.01
    # the command is 0.5 s old at t = 0.52 s (after the 20 ms actuator delay): the wheels stop
    assert speeds[400] > 0.3 and speeds[-1] < 0.05


def test_vo_failure_episode_is_survived_in_differential_mode(tmp_path):
    path = tmp_path / "vo"
    simulate(SimulationConfig(duration_s=30.0, seed=3, vo_failures=(VoFailure(10.0, 15.0),)), path)
    with open_log(path) as log:
        vo = log.read("/visual_odom")
        gt = log.read("/ground_truth")
    t = (vo.t_ns - 1_767_225_600_000_000_000) / 1e9  # seconds since the simulated log's start
    assert not np.any((t > 10.0) & (t < 15.0))  # feature loss: no poses
    # after re-initialisation VO lives in another map: shifted by the jump (0.35, -0.25) m, plus drift
    after = t > 17.0
    dx = vo.position[after, 0] - np.interp(vo.t_ns[after], gt.t_ns, gt.position[:, 0])
    dy = vo.position[after, 1] - np.interp(vo.t_ns[after], gt.t_ns, gt.position[:, 1])
    assert np.median(dx) == pytest.approx(0.35, abs=0.05) and np.median(dy) == pytest.approx(-0.25, abs=0.05)
    summary = pipeline.ekf(path, preset="paper")
    assert summary["sensors"]["vo"]["used"] > 0
    with open_log(path) as log:
        from ddr_replay.pipeline.estimating import run_ekf
        from ddr_replay.scenario.presets import load_preset

        trace = run_ekf(log, load_preset("paper")).trace()
    # the fused pose does not jump at the re-initialisation: it stays within centimetres of the truth
    ex = trace.state[:, 0] - np.interp(trace.t_ns, gt.t_ns, gt.position[:, 0])
    ey = trace.state[:, 1] - np.interp(trace.t_ns, gt.t_ns, gt.position[:, 1])
    assert np.max(np.hypot(ex, ey)) < 0.1


def test_a_shorter_run_again_drops_the_failures_after_its_end():
    # a swept duration on the VO-failure sample log was refused as a whole ("starts after the end")
    from ddr_replay.logs import open_log
    from ddr_replay.simulation.simulator import config_of_scenario

    with open_log("sample_logs/create3_intelligent_vo_failure") as log:
        scenario = log.scenario
    assert [(f.start_s, f.end_s) for f in config_of_scenario(scenario).vo_failures] == [(30.0, 40.0)]
    short = config_of_scenario(scenario, duration_s=20.0)
    short.check()
    assert short.vo_failures == ()
    assert len(config_of_scenario(scenario, duration_s=35.0).vo_failures) == 1  # begun before the end: kept
