"""APE / RPE against closed-form cases: known rigid and similarity motions, constant drift, and the
association rules on awkward stamps."""

from __future__ import annotations

import numpy as np
import pytest

from ddr_replay import geometry
from ddr_replay.errors import UsageError
from ddr_replay.metrics.alignment import umeyama
from ddr_replay.metrics.association import associate_interpolated, associate_nearest
from ddr_replay.metrics.evaluation import Settings, evaluate_ape, evaluate_rpe
from ddr_replay.metrics.pose_error import RELATIONS
from ddr_replay.metrics.trajectory import PoseTrajectory, quaternions, rotation_angles, rotation_matrices


def helix(n=400, dt=0.05, t0=100.0):
    """A climbing, rolling helix: every coordinate and every rotation axis moves."""
    t = t0 + dt * np.arange(n)
    s = 0.05 * np.arange(n)
    pos = np.column_stack([2 * np.cos(s), 2 * np.sin(s), 0.3 * s])
    q = geometry.from_rpy(0.2 * np.sin(s), 0.1 * np.cos(2 * s), s + np.pi / 2)
    return PoseTrajectory.of("ref", t, pos, q)


def moved(traj, R, t, s=1.0, name="est"):
    moved = traj.transformed(R, t, s)
    return PoseTrajectory.of(name, traj.t_s, moved.position, moved.orientation)


R0 = rotation_matrices(geometry.from_rpy(0.3, -0.4, 1.1)[None])[0]
T0 = np.array([4.0, -2.0, 1.5])


@pytest.mark.parametrize("relation", RELATIONS)
def test_se3_alignment_recovers_a_rigid_motion_and_errors_vanish(relation):
    ref = helix()
    est = moved(ref, R0.T, -R0.T @ T0)  # the estimate is the reference seen from another frame
    ev = evaluate_ape(ref, est, Settings(align=True, pose_relation=relation))
    np.testing.assert_allclose(ev.alignment.rotation, R0, atol=1e-9)
    np.testing.assert_allclose(ev.alignment.translation, T0, atol=1e-9)
    assert ev.errors.stats.max < 1e-6
    assert ev.errors.errors.size == len(ref)


def test_sim3_alignment_recovers_the_scale():
    ref = helix()
    est = moved(ref, R0.T, [1.0, 2.0, 3.0], s=0.25)
    ev = evaluate_ape(ref, est, Settings(align=True, correct_scale=True))
    assert ev.alignment.scale == pytest.approx(4.0, rel=1e-9)
    assert ev.errors.stats.rmse < 1e-9
    se3 = evaluate_ape(ref, est, Settings(align=True))  # without scale the error stays
    assert se3.errors.stats.rmse > 0.1


def test_unaligned_ape_of_a_constant_offset_is_the_offset_in_3d():
    ref = helix()
    est = PoseTrajectory.of("est", ref.t_s, ref.position + np.array([0.0, 0.0, 0.7]), ref.orientation)
    ev = evaluate_ape(ref, est)
    assert ev.errors.stats.rmse == pytest.approx(0.7, abs=1e-12)  # z is compared, not dropped
    assert ev.dimension == "3-D"
    flat = evaluate_ape(ref, est, Settings(project_to_plane="xy"))
    assert flat.errors.stats.rmse == pytest.approx(0.0, abs=1e-12)
    assert flat.dimension == "projected to the xy plane"


def test_origin_alignment_puts_the_first_poses_together():
    ref = helix()
    est = moved(ref, R0, T0)
    ev = evaluate_ape(ref, est, Settings(align_origin=True))
    assert ev.errors.stats.max < 1e-9


def test_rpe_of_a_constant_drift_per_step():
    """The estimate overshoots every step by 1 cm along its own x axis: RPE(delta = k frames) = k cm."""
    n = 200
    yaw = 0.02 * np.arange(n)
    step = 0.1
    true_pos = np.column_stack([np.cumsum(step * np.cos(yaw)), np.cumsum(step * np.sin(yaw)), np.zeros(n)])
    est_pos = np.column_stack(
        [np.cumsum((step + 0.01) * np.cos(yaw)), np.cumsum((step + 0.01) * np.sin(yaw)), np.zeros(n)]
    )
    # Poses whose x axis points along each step, so the drift is along body x from pose to pose.
    heading = np.arctan2(np.diff(true_pos[:, 1], prepend=0.0), np.diff(true_pos[:, 0], prepend=0.0))
    q = geometry.from_rpy(0 * yaw, 0 * yaw, heading)
    t = np.arange(n) * 0.1
    ref, est = PoseTrajectory.of("ref", t, true_pos, q), PoseTrajectory.of("est", t, est_pos, q)
    one = evaluate_rpe(ref, est, Settings(delta=1))
    np.testing.assert_allclose(one.errors.errors[1:], 0.01, rtol=1e-9)
    five = evaluate_rpe(ref, est, Settings(delta=5))
    assert five.errors.errors.size == (n - 1) // 5
    np.testing.assert_allclose(np.median(five.errors.errors), 0.05, rtol=0.05)
    angles = evaluate_rpe(ref, est, Settings(delta=1, pose_relation="angle_deg"))
    assert angles.errors.stats.max < 1e-9  # the drift is pure translation


def test_rpe_pairs_by_path_length():
    ref = helix()
    ev = evaluate_rpe(ref, ref, Settings(delta=1.0, delta_unit="m"))
    i, j = ev.errors.pair_index.T
    d = ref.distances()
    assert np.all(d[j] - d[i] >= 1.0) and np.all(d[j - 1] - d[i] < 1.0)  # the first pose at or past 1 m
    assert ev.errors.stats.max < 1e-9


def test_stats_are_those_of_the_errors():
    ref = helix(n=5)
    offsets = np.array([0.0, 1.0, 2.0, 3.0, 10.0])
    est = PoseTrajectory.of("est", ref.t_s, ref.position + offsets[:, None] * [1, 0, 0], ref.orientation)
    s = evaluate_ape(ref, est).errors.stats
    assert [s.min, s.max, s.median, s.mean] == pytest.approx([0.0, 10.0, 2.0, 3.2], abs=1e-12)
    assert s.sse == pytest.approx(114.0)
    assert s.rmse == pytest.approx(np.sqrt(114.0 / 5))
    assert s.std == pytest.approx(np.std(offsets))


def test_umeyama_refuses_degenerate_points():
    x = np.zeros((10, 3))
    with pytest.raises(UsageError, match="degenerate"):
        umeyama(x, x)


def test_quaternion_and_angle_conversions_round_trip():
    rng = np.random.default_rng(3)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[:3] = [[0, 0, 0, 1], [1, 0, 0, 0], [0, np.sqrt(0.5), 0, np.sqrt(0.5)]]  # 0, 180 and 90 degrees
    back = quaternions(rotation_matrices(q))
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=1)), 1.0, atol=1e-12)
    angle = rotation_angles(rotation_matrices(q))
    np.testing.assert_allclose(angle, 2 * np.arccos(np.clip(np.abs(q[:, 3]), 0, 1)), atol=1e-7)
    assert angle[:3] == pytest.approx([0.0, np.pi, np.pi / 2])


# -- association ---------------------------------------------------------------------------------


def traj(name, t):
    t = np.asarray(t, float)
    return PoseTrajectory.of(name, t, np.column_stack([t, 0 * t, 0 * t]), np.tile([0, 0, 0, 1.0], (t.size, 1)))


def test_the_shorter_trajectory_drives_and_each_of_its_poses_is_used_once():
    ref = traj("ref", [0.0, 0.1, 0.2, 0.3])
    est = traj("est", np.arange(0, 0.31, 0.01))
    a = associate_nearest(ref, est, max_diff=0.01)
    assert a.pairs == 4 and a.candidates == 4
    np.testing.assert_allclose(a.est.t_s, [0.0, 0.1, 0.2, 0.3])


def test_ties_go_to_the_earlier_pose_and_out_of_tolerance_poses_are_left_out():
    ref = traj("ref", [0.0, 1.0, 2.0])
    est = traj("est", [0.0, 0.5, 1.004, 1.5, 2.0])  # 0.5 and 1.5 are halfway: with 0.6 s tolerance
    a = associate_nearest(ref, est, max_diff=0.6)  # ref (3) drives: each ref pose once
    assert a.pairs == 3
    np.testing.assert_allclose(a.est.t_s, [0.0, 1.004, 2.0])
    b = associate_nearest(est, ref, max_diff=0.5)  # 3 poses drive (ref is now the estimate)
    np.testing.assert_allclose(b.ref.t_s, [0.0, 1.004, 2.0])
    c = associate_nearest(traj("r", [0.0, 1.0, 2.0, 3.0]), traj("e", [0.5, 2.5, 9.0]), max_diff=0.5)
    np.testing.assert_allclose(c.ref.t_s, [0.0, 2.0])  # halfway ties: the earlier pose; 9.0 unmatched


def test_duplicate_stamps_and_offsets():
    ref = traj("ref", [0.0, 1.0, 1.0, 2.0])
    est = traj("est", [1.0, 2.0, 3.0])
    a = associate_nearest(ref, est, max_diff=0.01)
    np.testing.assert_array_equal(a.ref.position[:, 0], [1.0, 2.0])
    shifted = traj("est", [1.25, 2.25, 3.25])
    with pytest.raises(UsageError, match=r"no poses of est .* ref"):
        associate_nearest(ref, shifted, max_diff=0.01)
    b = associate_nearest(ref, shifted, max_diff=0.01, offset=-0.25)
    assert b.pairs == 2


def test_interpolation_never_bridges_a_long_gap():
    ref = traj("ref", [0.0, 0.1, 0.2, 5.0, 5.1])
    est = traj("est", np.arange(0, 5.11, 0.05))
    a = associate_interpolated(ref, est, max_gap=0.3)
    assert np.all((a.est.t_s <= 0.2 + 1e-9) | (a.est.t_s >= 5.0 - 1e-9))
    assert a.dropped_in_gaps == int(np.sum((est.t_s > 0.2 + 1e-9) & (est.t_s < 5.0 - 1e-9)))
    np.testing.assert_allclose(a.ref.position[:, 0], a.est.t_s, atol=1e-12)  # linear in t
