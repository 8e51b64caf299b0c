"""ATE with SE(2) alignment and the relative-pose metric, against closed forms and evo."""

from __future__ import annotations

import numpy as np
import pytest

from mazebot.geometry import compose
from mazebot.metrics import associate, ate, relative_errors, umeyama_se2


def _circle(n: int = 200) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 10.0, n)
    return t, np.stack([np.cos(t), np.sin(t), t + np.pi / 2], axis=1)


def test_rigidly_moved_trajectory_has_zero_aligned_ate() -> None:
    t, ref = _circle()
    est = compose(np.array([1.0, 2.0, 0.5]), ref)
    r = ate(t, est, t, ref)
    assert r.rmse_m == pytest.approx(0.0, abs=1e-9)
    assert r.rotation_rad == pytest.approx(-0.5)
    assert ate(t, est, t, ref, align=False).rmse_m > 1.0


def test_constant_offset_unaligned() -> None:
    t, ref = _circle()
    est = ref.copy()
    est[:, 0] += 0.3
    assert ate(t, est, t, ref, align=False).rmse_m == pytest.approx(0.3)


def test_umeyama_recovers_rotation() -> None:
    rng = np.random.default_rng(1)
    src = rng.normal(size=(50, 2))
    a = 0.7
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    dst = src @ rot.T + np.array([3.0, -1.0])
    r, t = umeyama_se2(src, dst)
    assert r == pytest.approx(rot)
    assert t == pytest.approx([3.0, -1.0])


def test_association_interpolates_and_drops_outside() -> None:
    tr = np.array([0.0, 1.0, 2.0])
    ref = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    te = np.array([-1.0, 0.5, 1.5, 3.0])
    est = np.zeros((4, 3))
    e, r = associate(te, est, tr, ref, max_gap_s=1.0)
    assert len(e) == 2
    assert r[:, 0] == pytest.approx([0.5, 1.5])


def test_relative_errors() -> None:
    ref = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    est = np.array([[0.0, 0.0, 0.0], [1.1, 0.0, 0.0], [2.1, 0.0, 0.1]])
    dt, dr = relative_errors(est, ref, [[0, 1], [1, 2]])
    assert dt == pytest.approx([0.1, 0.0], abs=1e-12)
    assert dr == pytest.approx([0.0, 0.1])


def test_matches_evo_ape() -> None:
    evo_core = pytest.importorskip("evo.core")
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    rng = np.random.default_rng(3)
    t, ref = _circle(300)
    est = compose(np.array([0.4, -0.2, 0.3]), ref)
    est[:, :2] += rng.normal(scale=0.05, size=(len(t), 2))
    assert evo_core is not None

    def traj(p: np.ndarray) -> PoseTrajectory3D:
        xyz = np.column_stack([p[:, 0], p[:, 1], np.zeros(len(p))])
        quat = np.column_stack([np.cos(p[:, 2] / 2), np.zeros(len(p)), np.zeros(len(p)), np.sin(p[:, 2] / 2)])
        return PoseTrajectory3D(positions_xyz=xyz, orientations_quat_wxyz=quat, timestamps=t)

    tr, te = sync.associate_trajectories(traj(ref), traj(est))
    te.align(tr, correct_scale=False)
    m = metrics.APE(metrics.PoseRelation.translation_part)
    m.process_data((tr, te))
    assert ate(t, est, t, ref).rmse_m == pytest.approx(m.get_statistic(metrics.StatisticsType.rmse), rel=1e-6)


def _maps() -> tuple:
    from mazebot.grid import GridSpec, OccupancyGrid

    spec = GridSpec(0.0, 0.0, 1.0, 6, 3)
    truth = OccupancyGrid(spec, np.array([[100, -1, -1, 100, -1, -1],
                                          [100, -1, -1, 100, -1, -1],
                                          [100, 100, 100, 100, -1, -1]], dtype=np.int8))
    return spec, truth


def test_coverage_counts_only_cells_reachable_from_home() -> None:
    from mazebot.grid import OccupancyGrid
    from mazebot.metrics import coverage, reachable_free

    spec, truth = _maps()
    reach = reachable_free(truth, (1.5, 0.5))
    assert reach.sum() == 4  # the 2x2 room left of the wall at x = 3; the right room is not reachable
    est = OccupancyGrid.empty(spec)
    est.cells[0, 1:3] = -5
    est.cells[:, 4:] = -5  # known, but not reachable from home: does not count
    assert coverage(truth, est, (1.5, 0.5)) == pytest.approx(0.5)
    assert coverage(truth, est, (3.5, 0.5)) == 0.0  # home inside a wall


def test_map_accuracy_with_one_cell_hit_tolerance() -> None:
    from mazebot.grid import OccupancyGrid
    from mazebot.metrics import map_accuracy

    spec, truth = _maps()
    est = OccupancyGrid.empty(spec)
    est.cells[0, 0] = 50   # occupied, right
    est.cells[0, 1] = 50   # occupied beside a truth wall: within tolerance
    est.cells[0, 5] = 50   # occupied, two cells from any wall: wrong
    est.cells[1, 1] = -50  # free, right
    est.cells[1, 3] = -50  # free on a wall: wrong
    assert map_accuracy(truth, est) == pytest.approx(3 / 5)
