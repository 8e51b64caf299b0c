"""A 2D pose graph and its least-squares solution on SE(2).

Nodes are poses ``x_i = (x, y, θ)`` in the map frame; an edge ``(i, j, z, Ω)`` says that node j lies at
``z`` in the frame of node i, with information ``Ω`` (3, 3). The residual of an edge is

    e_ij = [ R(θ_z)ᵀ (R(θ_i)ᵀ (t_j − t_i) − t_z) ;  wrap(θ_j − θ_i − θ_z) ]

(Grisetti et al. 2010, "A tutorial on graph-based SLAM", §IV, the 2D case), and the solution minimises
``Σ ρ(e_ijᵀ Ω e_ij)``: a plain square for trusted edges (odometry, the filter's relative poses) and a
robust kernel for loop closures, so that a false closure pulls with a bounded force (Huber) or almost none
(Cauchy) once its error is large.

Two solvers: :func:`solve` — Levenberg–Marquardt on the sparse normal equations (``scipy.sparse``, the
robust kernels as iteratively reweighted least squares), the default — and :func:`solve_gtsam`, the same
problem handed to GTSAM's Levenberg–Marquardt (``pip install gtsam``), used to check the first and to
compare their speed (README: on the CARMEN graphs both reach the same cost; the scipy solver needs no
extra dependency and is faster at these sizes because the graph is built in numpy, not node by node).
Node 0 is held fixed (the map frame's gauge).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from ..geometry import wrap_angle
from .config import RobustKernel

FloatArray = NDArray[np.float64]

__all__ = ["PoseGraph", "RobustKernel", "SolveResult", "solve", "solve_gtsam"]


@dataclass(frozen=True, slots=True)
class SolveResult:
    """The optimised poses (N, 3), the robust cost before and after, iterations and wall time (s)."""

    poses: FloatArray
    cost0: float
    cost: float
    iterations: int
    seconds: float


@dataclass(slots=True)
class PoseGraph:
    """Nodes (initial estimates) and edges, in growable lists; :meth:`arrays` gives them as arrays."""

    nodes: list[FloatArray] = field(default_factory=list)
    edge_i: list[int] = field(default_factory=list)
    edge_j: list[int] = field(default_factory=list)
    edge_z: list[FloatArray] = field(default_factory=list)
    edge_info: list[FloatArray] = field(default_factory=list)
    edge_robust: list[bool] = field(default_factory=list)

    @property
    def n_nodes(self) -> int:
        return len(self.nodes)

    @property
    def n_edges(self) -> int:
        return len(self.edge_i)

    def add_node(self, pose: ArrayLike) -> int:
        """Add a node with initial estimate ``pose`` (3,); returns its index."""
        p = np.asarray(pose, dtype=np.float64).reshape(3).copy()
        if not np.isfinite(p).all():
            raise ValueError(f"node pose must be finite, got {p}")
        self.nodes.append(p)
        return len(self.nodes) - 1

    def add_edge(self, i: int, j: int, z: ArrayLike, info: ArrayLike, *, robust: bool = False) -> None:
        """Node ``j`` lies at ``z`` (3,) in node ``i``'s frame, with information ``info`` (3, 3)."""
        n = len(self.nodes)
        if not (0 <= i < n and 0 <= j < n and i != j):
            raise ValueError(f"edge ({i}, {j}) needs two distinct nodes of {n}")
        zz = np.asarray(z, dtype=np.float64).reshape(3).copy()
        om = np.asarray(info, dtype=np.float64).reshape(3, 3).copy()
        if not (np.isfinite(zz).all() and np.isfinite(om).all()):
            raise ValueError("edge measurement and information must be finite")
        self.edge_i.append(i)
        self.edge_j.append(j)
        self.edge_z.append(zz)
        self.edge_info.append(om)
        self.edge_robust.append(bool(robust))

    def set_poses(self, poses: ArrayLike) -> None:
        """Replace the nodes' estimates (N, 3), e.g. by a solution."""
        p = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if p.shape[0] != len(self.nodes):
            raise ValueError(f"{p.shape[0]} poses for {len(self.nodes)} nodes")
        self.nodes = [row.copy() for row in p]

    def arrays(self) -> tuple[FloatArray, NDArray[np.int64], NDArray[np.int64], FloatArray, FloatArray,
                              NDArray[np.bool_]]:
        """(poses (N, 3), i (E,), j (E,), z (E, 3), info (E, 3, 3), robust (E,))."""
        e = len(self.edge_i)
        return (np.asarray(self.nodes, dtype=np.float64).reshape(-1, 3),
                np.asarray(self.edge_i, dtype=np.int64), np.asarray(self.edge_j, dtype=np.int64),
                np.asarray(self.edge_z, dtype=np.float64).reshape(e, 3),
                np.asarray(self.edge_info, dtype=np.float64).reshape(e, 3, 3),
                np.asarray(self.edge_robust, dtype=np.bool_))


def residuals(poses: FloatArray, i: NDArray[np.int64], j: NDArray[np.int64], z: FloatArray) -> FloatArray:
    """Edge residuals (E, 3) at ``poses`` (the module docstring's e_ij)."""
    pi, pj = poses[i], poses[j]
    ci, si = np.cos(pi[:, 2]), np.sin(pi[:, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    lx = ci * dx + si * dy - z[:, 0]  # R_iᵀ (t_j − t_i) − t_z
    ly = -si * dx + ci * dy - z[:, 1]
    return np.stack(
        [cz * lx + sz * ly, -sz * lx + cz * ly, wrap_angle(pj[:, 2] - pi[:, 2] - z[:, 2])], axis=1
    )


def _jacobians(poses: FloatArray, i: NDArray[np.int64], j: NDArray[np.int64], z: FloatArray
               ) -> tuple[FloatArray, FloatArray]:
    """∂e/∂x_i and ∂e/∂x_j, (E, 3, 3) each."""
    pi, pj = poses[i], poses[j]
    dx, dy = pj[:, 0] - pi[:, 0], pj[:, 1] - pi[:, 1]
    e = z.shape[0]
    # A = R_zᵀ R_iᵀ (a rotation by −(θ_z + θ_i)); dA/dθ_i (t_j − t_i) for the heading column.
    c, s = np.cos(pi[:, 2] + z[:, 2]), np.sin(pi[:, 2] + z[:, 2])
    ja = np.zeros((e, 3, 3))
    jb = np.zeros((e, 3, 3))
    ja[:, 0, 0], ja[:, 0, 1] = -c, -s
    ja[:, 1, 0], ja[:, 1, 1] = s, -c
    ja[:, 0, 2] = -s * dx + c * dy
    ja[:, 1, 2] = -c * dx - s * dy
    ja[:, 2, 2] = -1.0
    jb[:, 0, 0], jb[:, 0, 1] = c, s
    jb[:, 1, 0], jb[:, 1, 1] = -s, c
    jb[:, 2, 2] = 1.0
    return ja, jb


def _robust(chi2: FloatArray, robust: NDArray[np.bool_], kernel: RobustKernel, delta: float
            ) -> tuple[FloatArray, FloatArray]:
    """Per-edge loss and IRLS weight for squared Mahalanobis distances ``chi2``."""
    loss = 0.5 * chi2
    w = np.ones_like(chi2)
    if kernel is RobustKernel.NONE or not robust.any():
        return loss, w
    c2 = chi2[robust]
    if kernel is RobustKernel.HUBER:
        c = np.sqrt(c2)
        big = c > delta
        lr = np.where(big, delta * c - 0.5 * delta * delta, 0.5 * c2)
        wr = np.where(big, delta / np.maximum(c, 1e-300), 1.0)
    else:
        lr = 0.5 * delta * delta * np.log1p(c2 / (delta * delta))
        wr = 1.0 / (1.0 + c2 / (delta * delta))
    loss[robust] = lr
    w[robust] = wr
    return loss, w


def cost(
    poses: FloatArray, graph: PoseGraph, kernel: RobustKernel = RobustKernel.HUBER, delta: float = 1.0
) -> float:
    """The graph's robust cost at ``poses``."""
    _, i, j, z, info, robust = graph.arrays()
    if i.size == 0:
        return 0.0
    r = residuals(poses, i, j, z)
    chi2 = np.einsum("ea,eab,eb->e", r, info, r)
    return float(_robust(chi2, robust, kernel, delta)[0].sum())


def solve(
    graph: PoseGraph,
    *,
    kernel: RobustKernel = RobustKernel.HUBER,
    delta: float = 1.0,
    iterations: int = 30,
    tolerance: float = 1e-6,
) -> SolveResult:
    """Levenberg–Marquardt on the sparse normal equations, from the nodes' current estimates.

    Each iteration linearises every edge, weights the robust ones by their IRLS weight, solves
    ``(H + λ diag H) Δ = −g`` with node 0 fixed, and keeps the step only when the robust cost falls
    (λ shrinks; else it grows and the step is retried). Stops when the relative cost change is below
    ``tolerance`` or after ``iterations`` linearisations.
    """
    t0 = time.perf_counter()
    x, i, j, z, info, robust = graph.arrays()
    n = x.shape[0]
    if n <= 1 or i.size == 0:
        return SolveResult(x, 0.0, 0.0, 0, time.perf_counter() - t0)

    def total(p: FloatArray) -> tuple[float, FloatArray, FloatArray]:
        r = residuals(p, i, j, z)
        chi2 = np.einsum("ea,eab,eb->e", r, info, r)
        loss, w = _robust(chi2, robust, kernel, delta)
        return float(loss.sum()), r, w

    c0, r, w = total(x)
    cur = c0
    lam = 1e-4
    it = 0
    # Block positions of the (i, i), (i, j), (j, i), (j, j) blocks in the 3N x 3N system.
    rows = np.concatenate([3 * i, 3 * i, 3 * j, 3 * j])
    cols = np.concatenate([3 * i, 3 * j, 3 * i, 3 * j])
    bi = (rows[:, None, None] + np.arange(3)[None, :, None]) + np.zeros((1, 1, 3), dtype=np.int64)
    bj = (cols[:, None, None] + np.arange(3)[None, None, :]) + np.zeros((1, 3, 1), dtype=np.int64)
    while it < iterations:
        it += 1
        ja, jb = _jacobians(x, i, j, z)
        wo = info * w[:, None, None]
        # H blocks Jaᵀ Ω Ja, Jaᵀ Ω Jb, Jbᵀ Ω Ja, Jbᵀ Ω Jb; gradient Jᵀ Ω e.
        aw = np.einsum("eka,ekl->eal", ja, wo)
        bw = np.einsum("eka,ekl->eal", jb, wo)
        blocks = np.concatenate([aw @ ja, aw @ jb, bw @ ja, bw @ jb])
        h = sp.csr_matrix((blocks.ravel(), (bi.ravel(), bj.ravel())), shape=(3 * n, 3 * n))
        g = np.zeros(3 * n)
        np.add.at(g, (3 * i[:, None] + np.arange(3)).ravel(), np.einsum("eal,el->ea", aw, r).ravel())
        np.add.at(g, (3 * j[:, None] + np.arange(3)).ravel(), np.einsum("eal,el->ea", bw, r).ravel())
        hf = h[3:, 3:].tocsc()  # node 0 fixed
        gf = g[3:]
        diag = hf.diagonal()
        improved = done = False
        while lam < 1e8:
            a = hf + sp.diags(lam * (diag + 1e-9))
            step = spla.spsolve(a.tocsc(), -gf)
            if not np.isfinite(step).all():
                lam *= 10.0
                continue
            cand = x.copy()
            cand[1:] += step.reshape(-1, 3)
            cand[:, 2] = wrap_angle(cand[:, 2])
            c_new, r_new, w_new = total(cand)
            if c_new <= cur:
                done = cur - c_new <= tolerance * max(cur, 1e-12)
                x, cur, r, w = cand, c_new, r_new, w_new
                lam = max(lam * 0.1, 1e-9)
                improved = True
                break
            lam *= 10.0
        if not improved or done:
            break
    return SolveResult(x, c0, cur, it, time.perf_counter() - t0)


def solve_gtsam(graph: PoseGraph, *, kernel: RobustKernel = RobustKernel.HUBER, delta: float = 1.0,
                iterations: int = 30, tolerance: float = 1e-6) -> SolveResult:
    """The same problem solved by GTSAM's Levenberg–Marquardt (needs ``pip install gtsam``).

    Node 0 gets a tight prior (GTSAM's gauge fix); the robust edges use GTSAM's Huber or Cauchy m-estimator
    with the same δ. The cost reported is this module's (:func:`cost`), so the two solvers compare.
    """
    import gtsam

    t0 = time.perf_counter()
    x, i, j, z, info, robust = graph.arrays()
    fg = gtsam.NonlinearFactorGraph()
    init = gtsam.Values()
    for k, p in enumerate(x):
        init.insert(k, gtsam.Pose2(float(p[0]), float(p[1]), float(p[2])))
    fg.add(
        gtsam.PriorFactorPose2(0, gtsam.Pose2(*map(float, x[0])), gtsam.noiseModel.Isotropic.Sigma(3, 1e-6))
    )
    for a, b, zz, om, rb in zip(i, j, z, info, robust, strict=True):
        model: Any = gtsam.noiseModel.Gaussian.Information(om)
        if rb and kernel is not RobustKernel.NONE:
            est = (gtsam.noiseModel.mEstimator.Huber.Create(delta) if kernel is RobustKernel.HUBER
                   else gtsam.noiseModel.mEstimator.Cauchy.Create(delta))
            model = gtsam.noiseModel.Robust.Create(est, model)
        fg.add(gtsam.BetweenFactorPose2(int(a), int(b), gtsam.Pose2(*map(float, zz)), model))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(iterations)
    params.setRelativeErrorTol(tolerance)
    res = gtsam.LevenbergMarquardtOptimizer(fg, init, params).optimize()
    out = np.asarray(gtsam.utilities.extractPose2(res), dtype=np.float64).reshape(-1, 3)  # keys 0..n-1
    c0 = cost(x, graph, kernel, delta)
    return SolveResult(out, c0, cost(out, graph, kernel, delta), iterations, time.perf_counter() - t0)


def info_diag(sigma_xy_m: float, sigma_rad: float) -> FloatArray:
    """A diagonal information matrix for position std ``sigma_xy_m`` and heading std ``sigma_rad``."""
    return np.diag([1.0 / sigma_xy_m**2, 1.0 / sigma_xy_m**2, 1.0 / sigma_rad**2])

