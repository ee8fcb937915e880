"""ddr-replay ape / rpe / export of TF chains on logs with known content, and against evo where it
is installed."""

from __future__ import annotations

import json
import shutil
import subprocess

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from cli.main import app
from ddr_replay import geometry
from ddr_replay.logs.messages import MessageFactory
from ddr_replay.logs.trajectory_files import read_tum
from ddr_replay.logs.writer import LogWriter

runner = CliRunner()
T0 = 1_700_000_000_000_000_000
N = 120
LIFT = 0.25  # base_footprint -> base_link, static


def run(*args):
    return runner.invoke(app, [str(a) for a in args])


def motion(i):
    """A climbing arc: base_footprint in odom (x, y, z, roll, pitch, yaw) at step i."""
    s = 0.05 * i
    return np.array([np.sin(s), 1 - np.cos(s), 0.02 * i, 0.1 * np.sin(s), 0.05 * s, s])


@pytest.fixture(scope="module")
def tf_log(tmp_path_factory):
    """/tf odom -> base_footprint (20 Hz, dynamic), /tf_static base_footprint -> base_link (lifted),
    /truth: base_link in odom as PoseStamped (closed form), /odom: the same with a 3-D offset of
    (0.1, 0, 0.2) m."""
    path = tmp_path_factory.mktemp("tf") / "log"
    with LogWriter(path, storage="mcap") as w:
        f = MessageFactory(w.ts)
        w.write(
            "/tf_static",
            T0,
            f.tf_message([f.transform_stamped(T0, "base_footprint", "base_link", (0, 0, LIFT), (0, 0, 0, 1))]),
        )
        for i in range(N):
            t = T0 + i * 50_000_000
            m = motion(i)
            q = tuple(geometry.from_rpy(*m[3:]))
            w.write("/tf", t + 1000, f.tf_message([f.transform_stamped(t, "odom", "base_footprint", tuple(m[:3]), q)]))
            lifted = m[:3] + geometry.rotate(np.array(q), np.array([0.0, 0.0, LIFT]))
            w.write("/truth", t + 2000, f.pose_stamped(t, tuple(lifted), q, frame_id="odom"))
            w.write("/odom", t + 3000, f.odometry(t, position=tuple(lifted + np.array([0.1, 0.0, 0.2])), orientation=q))
    return path


def ape_json(*args):
    result = run("ape", *args, "--json")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_tf_chain_through_a_static_transform_is_the_composed_pose(tf_log):
    out = ape_json(tf_log, "/truth", "/tf:odom.base_link", "-r", "full")
    assert out["pairs"] == N and out["max"] < 1e-9
    out = ape_json(tf_log, "/truth", "/tf:odom.base_footprint")  # without the lift: LIFT apart everywhere
    assert out["min"] == pytest.approx(LIFT, abs=1e-9) and out["max"] == pytest.approx(LIFT, abs=1e-9)


def test_3d_offset_is_measured_not_flattened(tf_log):
    out = ape_json(tf_log, "/truth", "/odom")
    assert out["rmse"] == pytest.approx(np.hypot(0.1, 0.2), abs=1e-9)
    assert out["dimension"] == "3-D"
    flat = ape_json(tf_log, "/truth", "/odom", "--project-to-plane", "xy")
    assert flat["rmse"] == pytest.approx(0.1, abs=1e-9) and flat["dimension"] == "projected to the xy plane"
    aligned = ape_json(tf_log, "/truth", "/odom", "-a")  # a constant offset: alignment removes it
    assert aligned["rmse"] < 1e-9
    np.testing.assert_allclose(aligned["alignment"]["translation"], [-0.1, 0.0, -0.2], atol=1e-9)


def test_rpe_of_a_constant_offset_is_zero(tf_log):
    result = run("rpe", tf_log, "/truth", "/odom", "--json", "--delta", "5")
    out = json.loads(result.stdout)
    assert out["pairs"] == (N - 1) // 5 and out["max"] < 1e-9


def test_no_match_is_one_line_naming_both_sources_and_ranges(tf_log):
    result = run("ape", tf_log, "/truth", "/odom", "--t-offset", "100")
    assert result.exit_code == 2
    message = result.output.strip()
    assert "\n" not in message and "/truth" in message and "/odom" in message and "1700000000.0" in message


@pytest.mark.parametrize(
    "args, fragment",
    [
        (("/truth", "/imu"), "no topic /imu"),
        (("/truth", "/tf:odom"), "TOPIC:PARENT.CHILD"),
        (("/truth", "/tf:odom.nowhere"), "/tf:odom.nowhere: frame 'nowhere' is not in the TF tree"),
        (("/truth", "/tf_static:base_footprint.base_link"), "static"),
        (("/truth", "/odom", "-r", "bogus"), "--pose-relation 'bogus'"),
        (("/truth", "/odom", "-a", "--align-origin"), "--align-origin cannot be combined"),
        (("/truth", "/odom", "--project-to-plane", "ab"), "--project-to-plane 'ab'"),
        (("/truth", "/odom", "--t-max-diff", "nan"), "--t-max-diff nan"),
        (("/truth",), "give LOG REF EST"),
    ],
)
def test_bad_sources_and_options_exit_2_with_one_line(tf_log, args, fragment):
    result = run("ape", tf_log, *args)
    assert result.exit_code == 2, result.output
    assert fragment in result.output and result.output.strip().count("\n") == 0


def test_export_tf_chain_round_trips_through_tum_csv_and_parquet(tf_log, tmp_path):
    for fmt in ("tum", "csv", "parquet"):
        out = tmp_path / f"base_link.{fmt}"
        result = run("export", tf_log, "--topic", "/tf:odom.base_link", "-o", out)
        assert result.exit_code == 0, result.output
    t, pos, _q = read_tum(tmp_path / "base_link.tum")
    assert t.size == N and t[1] - t[0] == pytest.approx(0.05)
    expected = np.array([motion(i)[:3] for i in range(N)])
    expected[:, 2] += 0  # the lift along the tilted z axis:
    lift = geometry.rotate(geometry.from_rpy(*np.array([motion(i)[3:] for i in range(N)]).T), np.array([0, 0, LIFT]))
    np.testing.assert_allclose(pos, expected + lift, atol=1e-8)
    frame = pd.read_csv(tmp_path / "base_link.csv")
    assert list(frame.columns[:3]) == ["t_ns", "frame_id", "child_frame_id"] and frame["frame_id"][0] == "odom"
    # The files evaluate against the log's own topic: zero error, every pose paired.
    for fmt in ("tum", "csv", "parquet"):
        result = run("ape", tmp_path / "base_link.tum", tmp_path / f"base_link.{fmt}", "--json")
        out = json.loads(result.stdout)
        assert out["pairs"] == N and out["max"] < 1e-8


def test_save_results_and_plot(tf_log, tmp_path):
    result = run("rpe", tf_log, "/truth", "/odom", "--save-results", tmp_path / "res", "--plot", tmp_path / "rpe.png")
    assert result.exit_code == 0, result.output
    saved = json.loads((tmp_path / "res" / "result.json").read_text())
    errors = pd.read_parquet(tmp_path / "res" / "errors.parquet")
    assert len(errors) == saved["pairs"] and list(errors.columns) == ["error", "t_s", "distance_m", "pose_i", "pose_j"]
    assert (tmp_path / "rpe.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    again = run("rpe", tf_log, "/truth", "/odom", "--save-results", tmp_path / "res")
    assert again.exit_code == 2 and "--force" in again.output  # never over an earlier result silently


EVO_APE = shutil.which("evo_ape")


@pytest.mark.skipif(EVO_APE is None, reason="evo is not installed here (it is GPL-3.0: never a dependency)")
@pytest.mark.parametrize(
    "flags",
    [
        [],
        ["-a"],
        ["-a", "-s"],
        ["--align_origin", "-r", "angle_deg"],
        ["-a", "--project_to_plane", "xy", "-r", "full"],
        ["-s", "--align_origin"],  # evo's order: the scale alone, then the origin
    ],
)
def test_same_numbers_as_evo_ape(tf_log, tmp_path, flags):
    zipped = tmp_path / "evo.zip"
    subprocess.run(
        [EVO_APE, "mcap", str(tf_log), "/truth", "/odom", *flags, "--save_results", str(zipped), "--no_warnings"],
        check=True,
        capture_output=True,
    )
    import zipfile

    with zipfile.ZipFile(zipped) as z:
        stats = json.loads(z.read("stats.json"))
    ours = [f.replace("_", "-") if f.startswith("--") else f for f in flags]
    out = ape_json(tf_log, "/truth", "/odom", *ours)
    for key in ("rmse", "mean", "median", "std", "min", "max", "sse"):
        assert out[key] == pytest.approx(stats[key], rel=1e-6, abs=1e-12), key


def test_ekf_source_is_what_the_node_publishes_on_a_real_3d_log(shared_data, tmp_path):
    """robot_localization's test2.bag (ROS 1, a Jackal climbing 0.74 m): the EKF source equals the
    /odometry/filtered that `ekf --write-log` writes, and evo (where installed) gives the same numbers."""
    bag, yaml = (
        shared_data / "robot_localization" / "test2.bag",
        shared_data / "robot_localization" / "test_ekf_localization_node_bag2.yaml",
    )
    odom = "/jackal_velocity_controller/odom"
    direct = ape_json(bag, odom, "EKF", "--ekf-config", yaml)
    assert direct["pairs"] == 3060 and direct["dimension"] == "3-D"
    result = run("ekf", bag, "--config", yaml, "-o", tmp_path / "out", "--write-log")
    assert result.exit_code == 0, result.output
    filtered = next((tmp_path / "out").glob("*_filtered"))
    via_log = ape_json(filtered, odom, "/odometry/filtered")
    assert via_log["pairs"] == direct["pairs"] and via_log["rmse"] == pytest.approx(direct["rmse"], rel=1e-12)
    if EVO_APE is not None:
        zipped = tmp_path / "evo.zip"
        subprocess.run(
            [
                EVO_APE,
                "mcap",
                str(filtered),
                odom,
                "/odometry/filtered",
                "-a",
                "--save_results",
                str(zipped),
                "--no_warnings",
            ],
            check=True,
            capture_output=True,
        )
        import zipfile

        with zipfile.ZipFile(zipped) as z:
            stats = json.loads(z.read("stats.json"))
        assert ape_json(filtered, odom, "/odometry/filtered", "-a")["rmse"] == pytest.approx(stats["rmse"], rel=1e-6)


def test_non_finite_poses_are_left_out_and_said(tmp_path):
    rows = [
        "1.0 0 0 0 0 0 0 1",
        "2.0 nan 0 0 0 0 0 1",
        "3.0 2 0 0 0 0 0 1",
        "4.0 3 0 0 0 0 0 0",
    ]  # NaN; zero quaternion
    (tmp_path / "a.tum").write_text("\n".join(rows) + "\n")
    (tmp_path / "b.tum").write_text("1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n3.0 2 0 0 0 0 0 1\n4.0 3 0 0 0 0 0 1\n")
    result = run("ape", tmp_path / "a.tum", tmp_path / "b.tum", "--json")
    out = json.loads(result.stdout)
    assert out["ref"]["dropped_non_finite"] == 2 and out["pairs"] == 2 and out["max"] == 0.0
    assert "2 poses of" in result.stderr and "left out" in result.stderr
    bad = run("ape", tmp_path / "a.tum", tmp_path / "b.tum", "--n-to-align", "0")
    assert bad.exit_code == 2 and "--n-to-align 0" in bad.output


def test_scale_correction_then_origin_alignment_as_evo(tmp_path):
    """-s with --align-origin (refused before; evo takes it): the scale alone first, then the first
    poses made to coincide. An estimate that is the ground truth moved rigidly and halved about the
    world origin comes back exactly; origin alignment alone leaves the scale error."""
    t = np.arange(0.0, 20.0, 0.1)
    gt = np.column_stack([np.cos(0.3 * t), np.sin(0.3 * t), 0.05 * t])
    yaw = 0.3 * t + np.pi / 2
    a, shift = 0.4, np.array([1.0, -2.0, 0.5])
    rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    est = 0.5 * (gt @ rot.T + shift)

    def write(path, p, heading):
        q = geometry.from_rpy(np.zeros_like(heading), np.zeros_like(heading), heading)
        path.write_text(
            "".join(
                f"{ti:.3f} {x:.9f} {y:.9f} {z:.9f} {qq[0]:.9f} {qq[1]:.9f} {qq[2]:.9f} {qq[3]:.9f}\n"
                for ti, (x, y, z), qq in zip(t, p, q, strict=True)
            )
        )

    write(tmp_path / "gt.tum", gt, yaw)
    write(tmp_path / "est.tum", est, yaw + a)
    both = ape_json(tmp_path / "gt.tum", tmp_path / "est.tum", "-s", "--align-origin")
    assert both["rmse"] < 1e-6 and both["alignment"]["method"] == "scale+origin"
    assert both["alignment"]["scale"] == pytest.approx(2.0, rel=1e-6)
    assert ape_json(tmp_path / "gt.tum", tmp_path / "est.tum", "--align-origin")["rmse"] > 0.1
    refused = run("ape", tmp_path / "gt.tum", tmp_path / "est.tum", "-a", "--align-origin")
    assert refused.exit_code == 2 and "cannot be combined with --align" in refused.stderr


def test_rpe_point_distance_error_ratio_as_evo(tmp_path):
    """evo's seventh RPE relation (refused before): |dist_est - dist_ref| in % of dist_ref per pair;
    a pair whose reference did not move is left out. An estimate 10 % larger about the origin is
    10 % on every pair."""
    t = np.arange(0.0, 10.0, 0.1)
    x = np.where(t < 5.0, t, 5.0)  # still for the last 5 s: those pairs' reference does not move
    q = "0 0 0 1"
    (tmp_path / "gt.tum").write_text(
        "".join(f"{ti:.2f} {a:.9f} {0.2 * a:.9f} 0 {q}\n" for ti, a in zip(t, x, strict=True))
    )
    (tmp_path / "est.tum").write_text(
        "".join(f"{ti:.2f} {1.1 * a:.9f} {0.22 * a:.9f} 0 {q}\n" for ti, a in zip(t, x, strict=True))
    )
    result = run("rpe", tmp_path / "gt.tum", tmp_path / "est.tum", "-r", "point_distance_error_ratio", "--json")
    assert result.exit_code == 0, result.output
    s = json.loads(result.stdout)
    assert s["min"] == pytest.approx(10.0, rel=1e-6) and s["max"] == pytest.approx(10.0, rel=1e-6)
    assert s["unit"] == "%"
    refused = run("ape", tmp_path / "gt.tum", tmp_path / "est.tum", "-r", "point_distance_error_ratio")
    assert refused.exit_code == 2 and "--pose-relation" in refused.stderr
