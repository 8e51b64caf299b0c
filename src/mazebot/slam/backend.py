"""The loop-closing back end over the particle filter: nodes, submaps, closures, the pose graph.

The filter (:class:`~mazebot.slam.slam.Slam`) is the front end: locally accurate, but on one growing map
its error grows with every loop. The back end, after Cartographer (Hess et al. 2016) and slam_toolbox
(Macenski & Jambrecic 2021), keeps

- **nodes**: the filter's pose every few decimetres of motion, with its scan; consecutive nodes are
  joined by the filter's relative pose (an edge with information from :class:`LoopClosureConfig`);
- **submaps** (:mod:`.submaps`): every ``submap_nodes`` nodes a small grid in its first node's frame;
- **closures**: each new node's scan is matched by branch and bound (:mod:`.matcher`) against the
  finished submaps that lie more than ``min_loop_travel_m`` of travel behind it and whose window reaches
  the node's estimate; an unambiguous match above the score threshold is polished by Gauss–Newton on the
  submap's likelihood field (:mod:`.refine`) and becomes an edge anchor → node with a robust kernel;
- **the pose graph** (:mod:`.pose_graph`), solved after closures (at most every ``optimize_every_nodes``
  nodes) and at the end.

It never touches the filter itself: :meth:`LoopClosure.add` takes the filter's output and returns nothing;
:meth:`LoopClosure.step` does the searching and solving and returns a :class:`Correction` that the caller
may apply to the filter with :func:`adopt` (``LoopClosureConfig.correct_filter``, off by default: the
offline run keeps the filter as it is and takes the graph's trajectory at the end, when
:meth:`LoopClosure.choose` finds its map at least as consistent with the scans). Every scan
the filter produced is kept relative to its latest node, so that :meth:`LoopClosure.trajectory` gives the
whole run on the optimised graph.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..geometry import compose, relative
from ..grid import GridSpec, OccupancyGrid
from .config import LoopClosureConfig, MappingConfig, PoseGraphSolver, RefineConfig, SensorModelConfig
from .mapping import extend_hits
from .matcher import MatchGrid, MatchResult, best_elsewhere, match_covariance, match_scan
from .pose_graph import PoseGraph, info_diag, residuals, solve, solve_gtsam
from .refine import inlier_fraction, refine_pose
from .scan import LocalScan, subsample_indices
from .submaps import Submap, build_submap, nearest_node, render, scan_consistency

FloatArray = NDArray[np.float64]

# The SLAM node's bound on the back end's work per filter update (SlamNodeConfig.loop_closure_max_matches):
# one scan-to-submap match, or one solution of the graph, per update.
LIVE_MAX_MATCHES = 1

__all__ = [
    "LIVE_MAX_MATCHES",
    "Closure",
    "ClosureChecks",
    "Correction",
    "LoopClosure",
    "LoopClosureStats",
    "adopt",
    "cluster_confidence",
    "feed",
    "largest_consistent_set",
]


@dataclass(frozen=True, slots=True)
class Closure:
    """An accepted loop closure: node ``node`` lies at ``pose`` in the frame of node ``anchor`` of submap
    ``submap`` (its node nearest the match)."""

    node: int
    submap: int
    anchor: int
    pose: FloatArray
    score: float
    runner_up: float
    info: FloatArray  # (3, 3) the edge's information (matcher.match_covariance plus the loop_sigma floor)
    # The largest position standard deviation (m) of the match's score surface (matcher.match_covariance),
    # nan where it was not computed.
    sigma_m: float = math.nan


@dataclass(frozen=True, slots=True)
class ClosureChecks:
    """Settings of the back end beyond :class:`~mazebot.slam.config.LoopClosureConfig`.

    ``well_posed_sigma_m``: a chain of agreeing matches made against a single submap is accepted too when
    every one of them is pinned by its scan — the largest position standard deviation of its score
    surface (:func:`slide_sigma`, the score counting as ``well_posed_information_points`` endpoints) is at
    most this. The two-submap rule (``min_chain_submaps``) is there for scans slid along a corridor, and
    such a slide is what that deviation measures (slam_toolbox's ``loop_match_maximum_variance_coarse``);
    a corridor walked once before has one submap per stretch, so without this its revisits never close.
    0 turns it off. Measured (tuning seeds 1 and 2, ``--odom-noise default``, the back end replayed on the
    same filter run): ACES final ATE 0.167 -> 0.154 and 0.192 -> 0.141 m; CSAIL seed 1 0.105 m both (the
    final guard keeps the filter's: the graph's trajectory, 0.199 m against 0.143 without, draws a
    less sharp map).
    """

    well_posed_sigma_m: float = 0.05
    # The score counts as this many independent endpoints in that test (LoopClosureConfig's
    # cov_information_points, 12, makes every surface about as wide as its window: 0.23 m median on ACES;
    # 180, the matched endpoints: accepted single-submap matches 0.014 m median on ACES seed 1).
    well_posed_information_points: float = 180.0
    # Candidates compared (_confirm) in the filter's own node poses, the frame the submaps were drawn in,
    # instead of the graph's estimate, which earlier closures bend (on Intel seed 101 the last 65 nodes
    # had 1-13 candidates each, none accepted: they disagreed in the graph's estimate). Off: measured on
    # the tuning seeds (replayed, with the well-posed rule) ACES 1 0.154 -> 0.126 m, ACES 2 0.141 -> 0.134,
    # but CSAIL 1 0.105 -> 0.202 m (the graph's map as consistent as the filter's, 0.0232 m both, so the
    # guard keeps it; CSAIL's corrected poses draw a less consistent map, 0.0252 m, than either).
    judge_in_filter_frame: bool = False
    # Pairwise consistency (:meth:`LoopClosure._confirm_pairwise`, after Olson 2009's single-cluster
    # partitioning and Mangelson et al. 2018's maximum consistent set) instead of the rule that every
    # candidate of the window agree with every other: two candidates (or a candidate and a closure
    # accepted among the window's nodes) are consistent when the relative pose they imply between their
    # nodes agrees with the filter's steps between them (:meth:`LoopClosure._consistency`); the largest
    # consistent set (clique) is accepted when it passes the chain rules (or holds an accepted closure) and
    # Olson's confidence lambda1 / lambda2 of the consistency matrix (for two unconnected cliques, their
    # size ratio) is at least ``dominance``; the others are then rejected. Off: on the unseen seeds
    # (bench slam-carmen --loop-closure both, mean final ATE, old rule -> this) ACES 0.282 -> 0.257 m,
    # CSAIL 0.089 both, Intel 0.073 -> 0.076, Freiburg 0.086 -> 0.085 (docs/results.md).
    pairwise_consistency: bool = False
    dominance: float = 2.0
    # The agreement allowed (chain_agree_m, chain_agree_rad) grows by ``consistency_node_per_m`` per metre
    # of travel between the two nodes (the filter's steps drift) and ``consistency_per_m`` per metre
    # between their submaps' anchors (the graph's uncertainty between two old places), up to
    # ``consistency_max_agree_m``; the heading's allowance grows in proportion.
    consistency_per_m: float = 0.0
    consistency_node_per_m: float = 0.01
    consistency_max_agree_m: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.well_posed_sigma_m) and self.well_posed_sigma_m >= 0):
            raise ValueError(f"well_posed_sigma_m must be finite and >= 0, got {self.well_posed_sigma_m}")
        if not (math.isfinite(self.well_posed_information_points) and self.well_posed_information_points > 0):
            raise ValueError(
                f"well_posed_information_points must be finite and > 0, got "
                f"{self.well_posed_information_points}"
            )
        if not (math.isfinite(self.dominance) and self.dominance >= 1):
            raise ValueError(f"dominance must be finite and >= 1, got {self.dominance}")
        for name in ("consistency_per_m", "consistency_node_per_m", "consistency_max_agree_m"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v}")


@dataclass(frozen=True, slots=True)
class Correction:
    """What an optimisation changed for the filter: the latest node's filter pose ``frm`` is now ``to``.

    :meth:`apply` moves a later filter pose the same way (its offset from that node kept)."""

    frm: FloatArray
    to: FloatArray
    seconds: float

    def apply(self, pose: ArrayLike) -> FloatArray:
        return np.asarray(
            compose(self.to, relative(self.frm, np.asarray(pose, dtype=np.float64))), dtype=np.float64
        )

    @property
    def shift_m(self) -> float:
        return float(math.hypot(self.to[0] - self.frm[0], self.to[1] - self.frm[1]))


@dataclass(slots=True)
class LoopClosureStats:
    """Counters and times of the back end (the summary's ``loop_closure`` entry)."""

    nodes: int = 0
    submaps: int = 0
    searches: int = 0  # scan-to-submap matches run
    searches_spaced: int = 0  # ... and left out: the submap was searched from nearly here (search_spacing_m)
    searches_far: int = 0  # ... and left out: none of the submap's nodes within search_near_m of the node
    found: int = 0  # matches above the score threshold
    accepted: int = 0  # ... unambiguous and confirmed by others: loop edges added
    rejected_ambiguous: int = 0  # above the threshold, but another pose of the window fit almost as well
    # unambiguous, but no other match of the last nodes agreed with it (or, with pairwise consistency,
    # outside the set accepted among them)
    rejected_inconsistent: int = 0
    rejected_polish: int = 0  # the Gauss-Newton polish left too few endpoints on the submap's walls
    outliers: int = 0  # loop edges the final solution leaves beyond the robust kernel's scale
    optimizations: int = 0
    corrections: int = 0
    corrections_declined: int = 0  # solutions not handed to the filter: its map was as sharp (handback_guard)
    # The final choice (LoopClosure.choose): each trajectory's scan consistency (m; lower is sharper), and
    # whether the optimised trajectory was kept.
    consistency_filter_m: float = math.nan
    consistency_graph_m: float = math.nan
    graph_kept: bool = False
    search_seconds: list[float] = field(default_factory=list)  # per searched node
    # per optimisation (with the re-render, if any)
    optimize_seconds: list[float] = field(default_factory=list)

    def as_dict(self) -> dict[str, Any]:
        def ms(v: list[float]) -> dict[str, float]:
            a = np.asarray(v, dtype=np.float64) * 1e3
            if a.size == 0:
                return {"n": 0, "mean_ms": math.nan, "p95_ms": math.nan, "max_ms": math.nan}
            return {
                "n": int(a.size),
                "mean_ms": float(a.mean()),
                "p95_ms": float(np.percentile(a, 95)),
                "max_ms": float(a.max()),
            }

        out = {
            k: getattr(self, k)
            for k in (
                "nodes",
                "submaps",
                "searches",
                "searches_spaced",
                "searches_far",
                "found",
                "accepted",
                "rejected_ambiguous",
                "rejected_inconsistent",
                "rejected_polish",
                "outliers",
                "optimizations",
                "corrections",
                "corrections_declined",
                "consistency_filter_m",
                "consistency_graph_m",
                "graph_kept",
            )
        }
        out["search_time"] = ms(self.search_seconds)
        out["optimize_time"] = ms(self.optimize_seconds)
        return out


def slide_sigma(
    mg: MatchGrid, pts: FloatArray, pose: FloatArray, cfg: LoopClosureConfig, information_points: float
) -> float:
    """How far a match at ``pose`` could slide: the largest position standard deviation (m) of the score
    surface around it (:func:`~mazebot.slam.matcher.match_covariance` over ``cfg``'s covariance window, the
    score counting as ``information_points`` endpoints). A scan that pins its pose (corners, doorways in
    view) gives centimetres; a scan between two featureless walls, the window's spread along them."""
    c = match_covariance(
        mg,
        pts,
        pose,
        half_xy_m=cfg.cov_half_xy_m,
        half_rad=cfg.cov_half_rad,
        n_rad=cfg.cov_n_rad,
        information_points=information_points,
    )
    return float(np.sqrt(np.linalg.eigvalsh(c[:2, :2]).max()))


def largest_consistent_set(adj: NDArray[np.bool_], among: NDArray[np.bool_] | None = None) -> list[int]:
    """A largest set of mutually consistent vertices (a clique) of the consistency matrix ``adj``
    (symmetric), among the vertices ``among`` (all by default); sorted indices.

    Greedy, from every vertex in turn: the clique grows by the vertex consistent with the most of those
    still consistent with all its members (the heuristic of Mangelson et al. 2018's PCM; exact on the
    small, nearly clustered sets a window's matches make), the largest kept (the first of equals)."""
    n = adj.shape[0]
    idx = np.arange(n) if among is None else np.flatnonzero(among)
    if idx.size == 0:
        return []
    sub = np.asarray(adj, dtype=np.bool_)[np.ix_(idx, idx)].copy()
    np.fill_diagonal(sub, False)
    best: list[int] = []
    for v in range(idx.size):
        clique = [v]
        mask = sub[v].copy()
        while mask.any():
            cand = np.flatnonzero(mask)
            deg = sub[np.ix_(cand, cand)].sum(axis=1)
            u = int(cand[int(np.argmax(deg))])
            clique.append(u)
            mask &= sub[u]
        if len(clique) > len(best):
            best = clique
    return sorted(int(idx[q]) for q in best)


def cluster_confidence(adj: NDArray[np.bool_]) -> float:
    """Olson's (2009) confidence in the dominant cluster of the consistency matrix ``adj`` (ones on the
    diagonal): the ratio of its two largest eigenvalues, inf when the second is not positive. Two
    unconnected cliques of sizes a >= b give a / b; one clique with scattered outliers, its size over 1."""
    a = np.asarray(adj, dtype=np.float64).copy()
    if a.shape[0] < 2:
        return math.inf
    np.fill_diagonal(a, 1.0)
    ev = np.linalg.eigvalsh(0.5 * (a + a.T))
    return math.inf if ev[-2] <= 1e-9 else float(ev[-1] / ev[-2])


class LoopClosure:
    """The back end's state; see the module docstring.

    Args:
        cfg: the back end's settings.
        mapping: the filter's mapping settings (submaps and re-rendered maps are traced the same way).
        sensor: the filter's sensor model (the polish's likelihood field).
        keep_scans: keep every scan given to :meth:`add`, for :meth:`render_all` and :meth:`choose` at the
            end of a run. False (the SLAM node): only the nodes' scans are kept (an hour of 8 Hz scans is
            0.4 GB, a node every 0.2 m of travel a twentieth of that); then :meth:`render_all` draws the
            nodes' scans (:meth:`render_nodes`) and :meth:`choose` keeps the filter's trajectory.
    """

    def __init__(
        self,
        cfg: LoopClosureConfig,
        mapping: MappingConfig,
        sensor: SensorModelConfig,
        checks: ClosureChecks | None = None,
        *,
        keep_scans: bool = True,
    ) -> None:
        self.cfg = cfg
        self.keep_scans = keep_scans
        self.checks = checks if checks is not None else ClosureChecks()
        self.mapping = mapping
        self.sensor = sensor
        self.graph = PoseGraph()
        self.stats = LoopClosureStats()
        self.submaps: list[Submap] = []
        self.closures: list[Closure] = []
        self._scans: list[LocalScan] = []  # per node
        self._travel: list[float] = []  # per node: filter travel (m) from the start
        self._open: list[int] = []  # nodes of the submap being filled
        self._last_frame: FloatArray | None = None  # the latest node's pose in the filter's current frame
        self._traj_node: list[int] = []  # per filter pose: its node and its offset from it
        self._traj_rel: list[FloatArray] = []
        self._traj_scan: list[LocalScan] = []
        self._pending = 0  # loop edges since the last optimisation
        self._since_opt = 0  # nodes since the last optimisation
        self._to_search: list[int] = []
        self._untracked = False  # the filter was lost since the last pose given (untracked)
        self._searched_by: dict[int, int] = {}  # per submap: the last node that searched it
        self._job: Iterator[int] | None = None  # the search under way (a bounded step may pause it)
        self._frame_poses: list[FloatArray] = []  # per node: the filter's pose when it was made
        # per node: where the filter's map has its scan (its own pose, or the graph's at the last hand-back)
        self._belief: list[FloatArray] = []
        self._candidates: list[Closure] = []  # matches waiting for support (see _confirm)
        self._recent: list[Closure] = []  # closures accepted within the last chain_nodes nodes
        self._from_anchor = np.zeros(3)  # the latest node's pose in the open submap's anchor frame

    # ------------------------------------------------------------------ input (cheap: on the filter's path)

    @property
    def n_nodes(self) -> int:
        return self.graph.n_nodes

    def add(self, pose: ArrayLike, scan: LocalScan, *, weak: bool = False) -> bool:
        """Take the filter's estimate ``pose`` (3,) for ``scan``; returns whether it became a node.

        ``weak``: the filter's step since the last node is not to be trusted (it jumped onto the map,
        :attr:`~mazebot.slam.slam.Slam.jumps`, or was lost since, :meth:`untracked`): the edge gets a
        metre's and a radian's standard deviation instead, and the closures place the nodes on each side.
        """
        p = np.asarray(pose, dtype=np.float64).reshape(3).copy()
        cfg = self.cfg
        weak = weak or self._untracked
        self._untracked = False
        made = self._last_frame is None
        if self._last_frame is None:
            self._new_node(p, scan, None, 0.0)
        else:
            rel = relative(self._last_frame, p)
            d = math.hypot(rel[0], rel[1])
            if d >= cfg.node_min_trans_m or abs(rel[2]) >= cfg.node_min_rot_rad or weak:
                self._new_node(p, scan, rel, d, weak=weak)
                made = True
        assert self._last_frame is not None
        self._traj_node.append(self.graph.n_nodes - 1)
        self._traj_rel.append(relative(self._last_frame, p))
        if self.keep_scans:
            self._traj_scan.append(scan)
        return made

    def untracked(self) -> None:
        """The filter was lost for an update (it maps nothing, and its pose is not a node): the next node's
        edge spans a stretch it did not track, so it is weak (as after a jump, :meth:`add`)."""
        self._untracked = True

    def _new_node(
        self, p: FloatArray, scan: LocalScan, rel: FloatArray | None, d: float, *, weak: bool = False
    ) -> None:
        cfg = self.cfg
        if rel is None:
            self.graph.add_node(p)
            self._travel.append(0.0)
        else:
            prev = self.graph.n_nodes - 1
            k = self.graph.add_node(compose(self.graph.nodes[prev], rel))
            self._travel.append(self._travel[prev] + d)
            if cfg.submap_edges:
                # Tied to the open submap's anchor by its pose in that frame (the steps since the anchor
                # composed): the filter's error against its local map does not add up step by step.
                src, z = self._open[0], np.asarray(compose(self._from_anchor, rel), dtype=np.float64)
                self._from_anchor = z
                d = self._travel[k] - self._travel[src]
            else:
                src, z = prev, rel
            sxy = 1.0 if weak else cfg.odom_sigma_xy_m + cfg.odom_sigma_per_m * d
            sth = 1.0 if weak else cfg.odom_sigma_rad + cfg.odom_sigma_rad_per_m * d
            self.graph.add_edge(src, k, z, info_diag(sxy, sth))
        self._last_frame = p
        self._frame_poses.append(p.copy())
        self._belief.append(p.copy())
        self._scans.append(scan)
        k = self.graph.n_nodes - 1
        self.stats.nodes += 1
        self._since_opt += 1
        self._open.append(k)
        if (
            len(self._open) >= cfg.submap_nodes
            or self._travel[k] - self._travel[self._open[0]] >= cfg.submap_travel_m
        ):
            self.submaps.append(
                build_submap(
                    self._open[0], self._open, np.asarray(self.graph.nodes), self._scans, self.mapping
                )
            )
            self.stats.submaps += 1
            self._open = [k]  # the next submap starts where this one ends (they overlap by a node)
            self._from_anchor = np.zeros(3)
        self._to_search.append(k)

    # ------------------------------------------------------------------ the work (off the filter's path)

    def step(self, *, optimize: bool = True, max_matches: int | None = None) -> Correction | None:
        """Search the new nodes for closures; optimise when closures are pending (rate-limited).

        ``max_matches`` bounds the step's work: at most that many scan-to-submap matches run (the search of
        a node may stop between two of its submaps and go on at the next step), or, when an optimisation
        is due, that alone (a bounded-time step: matches or one solve; a solve waiting for the queue to
        empty never came while the searches fell behind the nodes: 0 solutions in two laps of the ring
        corridor at one match per update). None does all that is pending. Whatever is left waits in the
        queue (:attr:`backlog`)."""
        if max_matches is not None and optimize and self._solve_due:
            return self.optimize()
        done = 0
        while (self._to_search or self._job is not None) and (max_matches is None or done < max_matches):
            if self._job is None:
                self._job = self._search(self._to_search.pop(0))
            if next(self._job, None) is None:
                self._job = None
            else:
                done += 1
        if max_matches is not None and done:
            return None
        if optimize and self._solve_due:
            return self.optimize()
        return None

    @property
    def _solve_due(self) -> bool:
        """Closures wait for a solution, and ``optimize_every_nodes`` nodes came since the last one."""
        return bool(self._pending) and self._since_opt >= self.cfg.optimize_every_nodes

    @property
    def backlog(self) -> int:
        """Nodes whose search has not finished (the queue a bounded :meth:`step` leaves)."""
        return len(self._to_search) + (self._job is not None)

    def _points(self, scan: LocalScan) -> FloatArray:
        """The scan's returned endpoints within the matching range, moved into their surface as the mapping
        moves its hits, evenly subsampled."""
        hit = scan.hit.copy()
        d = scan.ends - scan.origins
        hit &= np.hypot(d[:, 0], d[:, 1]) <= self.cfg.match_max_range_m
        idx = np.flatnonzero(hit)
        idx = idx[subsample_indices(idx.size, self.cfg.match_points)]
        e = extend_hits(
            scan.ends[idx],
            np.ones(idx.size, dtype=np.bool_),
            self.mapping.hit_offset_cells * self.mapping.meters_per_cell,
            scan.normals[idx],
        )
        return np.ascontiguousarray(e)

    def _search(self, node: int) -> Iterator[int]:
        """The search of ``node``'s scan against the submaps in reach: yields after each match (so that a
        bounded :meth:`step` can stop between two), confirms its candidates at the end. Its time (the
        summary's ``search_time``) excludes the pauses between steps."""
        cfg = self.cfg
        t0 = time.perf_counter()
        spent = 0.0
        est = np.asarray(self.graph.nodes)
        travel = self._travel[node]
        pts: FloatArray | None = None
        searched = False
        reach: list[tuple[float, int, FloatArray]] = []
        for si, sm in enumerate(self.submaps):
            if self._travel[sm.nodes[-1]] > travel - cfg.min_loop_travel_m:
                continue
            center = relative(est[sm.anchor], est[node])
            if math.hypot(center[0], center[1]) > sm.radius_m + cfg.window_xy_m:
                continue
            if self._searched_recently(si, node, est):
                self.stats.searches_spaced += 1
                continue
            # Rank by how near the node comes to the submap's own nodes: those submaps saw this place.
            near = float(np.hypot(sm.node_poses[:, 0] - center[0], sm.node_poses[:, 1] - center[1]).min())
            if near > cfg.search_near_m:
                self.stats.searches_far += 1
                continue
            reach.append((near, si, center))
        reach.sort(key=lambda r: r[0])
        for _, si, center in reach[: cfg.max_searches_per_node]:
            sm = self.submaps[si]
            if pts is None:
                pts = self._points(self._scans[node])
                if pts.shape[0] < 10:
                    return
            if searched:  # a pause between two matches: the next step goes on from here
                spent += time.perf_counter() - t0
                yield node
                t0 = time.perf_counter()
            searched = True
            self.stats.searches += 1
            self._searched_by[si] = node
            m = match_scan(
                sm.match_grid(cfg),
                pts,
                center,
                half_xy_m=cfg.window_xy_m,
                half_rad=cfg.window_rad,
                min_score=cfg.min_score,
                # the verify window's search (_runner_up) answers for this one's runner-up when it holds it
                runner_up_margin=None if cfg.verify_holds_window else cfg.runner_up_margin,
                exclude_m=cfg.exclude_m,
                max_range_m=cfg.match_max_range_m,
            )
            if m is None:
                continue
            self.stats.found += 1
            runner = self._runner_up(sm, pts, m)
            if runner > m.score - cfg.runner_up_margin:
                self.stats.rejected_ambiguous += 1
                continue
            pose = self._polish(sm, m.pose, pts)
            if pose is None:
                self.stats.rejected_polish += 1
                continue
            # Chain edges: tied to the submap's node nearest the match (the chain bends inside the submap);
            # submap edges: to the submap's frame, which the submap's nodes are tied to as well.
            near, z = (sm.anchor, pose) if cfg.submap_edges else nearest_node(sm, pose)
            cov = (
                match_covariance(
                    sm.match_grid(cfg),
                    pts,
                    pose,
                    half_xy_m=cfg.cov_half_xy_m,
                    half_rad=cfg.cov_half_rad,
                    n_rad=cfg.cov_n_rad,
                    information_points=cfg.cov_information_points,
                )
                if cfg.closure_covariance
                else np.zeros((3, 3))
            )
            sigma = math.nan
            if self.checks.well_posed_sigma_m > 0:
                sigma = slide_sigma(
                    sm.match_grid(cfg), pts, pose, cfg, self.checks.well_posed_information_points
                )
            # The edge's residual is in the node's frame (pose_graph.residuals): rotate the submap-frame
            # covariance by the match's heading, and add the floor of the edge's own standard deviations.
            rot = np.eye(3)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            rot[:2, :2] = [[c, s], [-s, c]]
            cov = rot @ cov @ rot.T + np.diag(
                [cfg.loop_sigma_xy_m**2, cfg.loop_sigma_xy_m**2, cfg.loop_sigma_rad**2]
            )
            self._candidates.append(
                Closure(
                    node,
                    si,
                    near,
                    z,
                    m.score,
                    runner,
                    np.asarray(np.linalg.inv(cov), dtype=np.float64),
                    sigma,
                )
            )
        if searched:
            self._confirm(node)
            self.stats.search_seconds.append(spent + time.perf_counter() - t0)
            yield node

    def _searched_recently(self, si: int, node: int, est: FloatArray) -> bool:
        """Whether submap ``si`` was searched by a node within ``search_spacing_m`` of travel and
        ``search_spacing_rad`` of heading before ``node``."""
        cfg = self.cfg
        last = self._searched_by.get(si)
        if last is None or cfg.search_spacing_m <= 0:
            return False
        turned = abs(math.remainder(float(est[node, 2] - est[last, 2]), math.tau))
        near = self._travel[node] - self._travel[last] < cfg.search_spacing_m
        return near and turned < cfg.search_spacing_rad

    def _runner_up(self, sm: Submap, pts: FloatArray, m: MatchResult) -> float:
        """The best score of another place (more than ``exclude_m`` from the match ``m``) within the search
        window and within ``verify_xy_m`` of the match, above ``m.score − runner_up_margin`` (−inf: none).

        A scan that fits two places almost equally is one copy of a repeating structure (a corridor seen
        from inside, a row of identical rooms). When the verify window holds the search window
        (``LoopClosureConfig.verify_holds_window``) one search of it answers for both (:func:`match_scan`
        left its own out).
        """
        cfg = self.cfg
        runner = m.runner_up
        if cfg.verify_xy_m > cfg.window_xy_m:
            runner = max(
                runner,
                best_elsewhere(
                    sm.match_grid(cfg),
                    pts,
                    m.pose,
                    half_xy_m=cfg.verify_xy_m,
                    half_rad=cfg.window_rad,
                    exclude_m=cfg.exclude_m,
                    min_score=m.score - cfg.runner_up_margin,
                    max_range_m=cfg.match_max_range_m,
                ),
            )
        return runner

    def _implied(self, c: Closure, est: FloatArray) -> FloatArray:
        """How closure ``c`` would move its node from the graph's estimate (in the node's frame)."""
        return np.asarray(relative(est[c.node], compose(est[c.anchor], c.pose)), dtype=np.float64)

    def _confirm(self, node: int) -> None:
        """Accept the candidates that agree with each other and with nothing else: a group of candidates
        of ``min_chain`` distinct nodes among the last ``chain_nodes`` nodes, made against at least
        ``min_chain_submaps`` different submaps, that would move their nodes alike (``chain_agree_m`` /
        ``chain_agree_rad``) — or a candidate that agrees with a closure accepted among those nodes — and
        that no other candidate, nor accepted closure, of those nodes contradicts.

        Consecutive scans that close the same loop see the same drift, and over ten nodes the filter's
        error does not jump: two corrections of nearby nodes that differ by decimetres cannot both be
        true. A false match (a scan that fits a similar-looking place, which the score alone does not tell
        from the right one: on ACES false matches scored up to 0.73, true ones 0.56-0.80) moves its node
        somewhere else each time, or — a corridor's scans slid along it — alike each time, but only
        against the one submap whose walls it slid along: the submap that really holds the place puts the
        same scans elsewhere.
        """
        cfg = self.cfg
        horizon = node - cfg.chain_nodes
        expired = [c for c in self._candidates if c.node < horizon]
        self.stats.rejected_inconsistent += len(expired)
        self._candidates = [c for c in self._candidates if c.node >= horizon]
        self._recent = [c for c in self._recent if c.node >= horizon]
        if not self._candidates:
            return
        if self.checks.pairwise_consistency:
            self._confirm_pairwise()
            return
        est = self._judging_frame()
        cand = np.array([self._implied(c, est) for c in self._candidates])
        ref = np.array([self._implied(c, est) for c in self._recent]).reshape(-1, 3)

        def agree(a: FloatArray, d: FloatArray) -> NDArray[np.bool_]:
            return np.asarray(
                (np.hypot(a[:, 0] - d[0], a[:, 1] - d[1]) <= cfg.chain_agree_m)
                & (
                    np.abs(np.remainder(a[:, 2] - d[2] + math.pi, 2 * math.pi) - math.pi)
                    <= cfg.chain_agree_rad
                )
            )

        take: set[int] = set()
        for k, d in enumerate(cand):
            close = agree(cand, d)
            if not close.all():
                continue  # contradicted by another candidate: wait until one of them expires
            backed = ref.shape[0] > 0 and bool(agree(ref, d).any())
            if ref.shape[0] > 0 and not agree(ref, d).all():
                continue  # contradicted by an accepted closure
            group = [self._candidates[q] for q in np.flatnonzero(close)]
            wp = self.checks.well_posed_sigma_m
            chain = len({c.node for c in group}) >= cfg.min_chain and (
                len({c.submap for c in group}) >= cfg.min_chain_submaps
                or (wp > 0 and all(c.sigma_m <= wp for c in group))
            )
            if chain or backed:
                take.add(k)
        if not take:
            return
        keep = []
        for q, c in enumerate(self._candidates):
            if q not in take:
                keep.append(c)
                continue
            self.graph.add_edge(c.anchor, c.node, c.pose, c.info, robust=True)
            self.closures.append(c)
            self._recent.append(c)
            self.stats.accepted += 1
            self._pending += 1
        self._candidates = keep

    def _consistency(self, group: list[Closure]) -> NDArray[np.bool_]:
        """The consistency matrix of ``group`` (:meth:`_confirm_pairwise`): two closures are consistent
        when the relative pose they imply between their nodes (each node placed by its closure on its
        anchor) agrees with the nodes' relative pose in the judging frame (the filter's steps between
        them) within ``chain_agree_m`` / ``chain_agree_rad``, grown by
        ``ClosureChecks.consistency_node_per_m`` per metre of travel between the nodes and
        ``consistency_per_m`` per metre between the anchors (up to ``consistency_max_agree_m``; the
        heading's allowance grows in proportion).

        The cycle of Mangelson et al. 2018's pairwise consistency. Unlike comparing how far each closure
        would move its node in that node's own frame, it does not see a correction that turns with the
        robot, nor one that a heading error makes grow along the path, as a disagreement."""
        cfg, ch = self.cfg, self.checks
        est = self._judging_frame()
        n = len(group)
        node = np.array([c.node for c in group])
        anchor = np.array([c.anchor for c in group])
        placed = np.asarray(compose(est[anchor], np.array([c.pose for c in group]).reshape(-1, 3)))
        i, j = np.divmod(np.arange(n * n), n)
        implied = np.asarray(relative(placed[i], placed[j]))
        steps = np.asarray(relative(est[node[i]], est[node[j]]))
        r = np.asarray(relative(steps, implied)).reshape(n, n, 3)
        dxy = np.hypot(r[..., 0], r[..., 1])
        dth = np.abs(np.remainder(r[..., 2] + math.pi, 2 * math.pi) - math.pi)
        travel = np.asarray(self._travel)
        tn, ta = travel[node], travel[anchor]
        tol = (
            cfg.chain_agree_m
            + ch.consistency_node_per_m * np.abs(tn[:, None] - tn[None, :])
            + ch.consistency_per_m * np.abs(ta[:, None] - ta[None, :])
        )
        tol = np.minimum(tol, max(cfg.chain_agree_m, ch.consistency_max_agree_m))
        return np.asarray((dxy <= tol) & (dth <= cfg.chain_agree_rad * tol / cfg.chain_agree_m))

    def _confirm_pairwise(self) -> None:
        """:meth:`_confirm` by pairwise consistency (``ClosureChecks.pairwise_consistency``): among the
        window's candidates and the closures accepted among its nodes, the largest mutually consistent set
        (:func:`largest_consistent_set`) is accepted when Olson's confidence (:func:`cluster_confidence`)
        is at least ``ClosureChecks.dominance`` and its candidates make a chain (``min_chain`` nodes,
        ``min_chain_submaps`` submaps or all well-posed) or it holds an accepted closure; the other
        candidates are then rejected. Otherwise all wait (until they leave the window: rejected).

        Why groups (see :meth:`_confirm`): a false match moves its node somewhere else each time, or a
        corridor's slid scans alike but against one submap only. Unlike the rule that every candidate agree
        with every other, one stray match (or one submap that sits wrongly in the graph) does not hold back
        a large group that agrees, as long as that group clearly dominates.
        """
        cfg, ch = self.cfg, self.checks
        cands, recent = self._candidates, self._recent
        group = cands + recent
        adj = self._consistency(group)
        best = largest_consistent_set(adj)
        mine = [q for q in best if q < len(cands)]
        if not mine or cluster_confidence(adj) < ch.dominance * (1 - 1e-9):  # 4 / 2 is 1.99999...
            return
        members = [cands[q] for q in mine]
        backed = len(mine) < len(best)  # it holds a closure accepted among these nodes
        wp = ch.well_posed_sigma_m
        chain = len({c.node for c in members}) >= cfg.min_chain and (
            len({c.submap for c in members}) >= cfg.min_chain_submaps
            or (wp > 0 and all(c.sigma_m <= wp for c in members))
        )
        if not (chain or backed):
            return
        for c in members:
            self.graph.add_edge(c.anchor, c.node, c.pose, c.info, robust=True)
            self.closures.append(c)
            self._recent.append(c)
            self.stats.accepted += 1
            self._pending += 1
        self.stats.rejected_inconsistent += len(cands) - len(members)
        self._candidates = []

    def _judging_frame(self) -> FloatArray:
        """The node poses in which candidates are compared (:meth:`_confirm`): the graph's estimate, or
        with ``ClosureChecks.judge_in_filter_frame`` (and a filter never corrected) the filter's own
        poses, the frame its submaps were drawn in."""
        if self.checks.judge_in_filter_frame and not self.cfg.correct_filter:
            return np.asarray(self._frame_poses, dtype=np.float64).reshape(-1, 3)
        return np.asarray(self.graph.nodes)

    def _polish(self, sm: Submap, pose: FloatArray, pts: FloatArray) -> FloatArray | None:
        """Gauss–Newton from the branch-and-bound pose (a cell and an angle step off) on the submap's
        likelihood field; None when too few endpoints then lie on the submap's walls."""
        fld = sm.likelihood_field(self.sensor)
        rc = RefineConfig(max_correction_m=3 * self.mapping.meters_per_cell, max_correction_rad=0.05)
        res = refine_pose(pose, pts, fld, rc)
        out = res.pose if res.accepted else pose
        if inlier_fraction(out, pts, fld, 2.0 * self.sensor.sigma_hit_m) < self.cfg.min_score:
            return None
        return np.asarray(out, dtype=np.float64)

    def optimize(self) -> Correction | None:
        """Solve the graph; returns how the latest node moved (None with nothing to solve)."""
        if self.graph.n_nodes < 2 or self._last_frame is None:
            return None
        t0 = time.perf_counter()
        cfg = self.cfg
        solver = solve_gtsam if cfg.solver is PoseGraphSolver.GTSAM else solve
        res = solver(self.graph, kernel=cfg.kernel, delta=cfg.kernel_delta)
        self.graph.set_poses(res.poses)
        self.stats.optimizations += 1
        self._pending = 0
        self._since_opt = 0
        frm = self._last_frame.copy()
        to = res.poses[-1].copy()
        if cfg.correct_filter:
            self._last_frame = to.copy()  # the caller moves the filter onto it (Correction.apply)
        self.stats.optimize_seconds.append(time.perf_counter() - t0)
        return Correction(frm, to, time.perf_counter() - t0)

    def sharpens(self) -> bool:
        """Whether the current solution draws a sharper map round the latest node than the poses the
        filter's map holds (``handback_guard``): :func:`~mazebot.slam.submaps.scan_consistency` of the
        nearest nodes' scans (within ``handback_radius_m`` on the solution, at most
        ``handback_max_nodes``) at both sets of poses, lower by ``handback_margin`` of the filter's at
        least; times are added to the last optimisation's."""
        t0 = time.perf_counter()
        cfg = self.cfg
        est = self.node_poses()
        belief = np.asarray(self._belief, dtype=np.float64).reshape(-1, 3)
        d = np.hypot(est[:, 0] - est[-1, 0], est[:, 1] - est[-1, 1])
        near = np.flatnonzero(d <= cfg.handback_radius_m)
        near = near[np.argsort(d[near], kind="stable")[: cfg.handback_max_nodes]]
        scans = [self._scans[k] for k in near]
        now = scan_consistency(est[near], scans, self.mapping)
        held = scan_consistency(belief[near], scans, self.mapping)
        if self.stats.optimize_seconds:
            self.stats.optimize_seconds[-1] += time.perf_counter() - t0
        return bool(now < (1.0 - cfg.handback_margin) * held)

    def adopted(self) -> None:
        """The filter took the current solution (:func:`adopt` on :meth:`render_nodes`): its map now holds
        every node's scan at the solution's pose."""
        self._belief = [p.copy() for p in self.node_poses()]

    def decline(self, corr: Correction) -> None:
        """Leave the filter as it is after ``corr`` (with ``correct_filter``): the graph keeps its
        solution, and the next node is tied to the latest one by the filter's own step, as without
        ``correct_filter``."""
        self._last_frame = np.asarray(corr.frm, dtype=np.float64).copy()

    # ------------------------------------------------------------------ results

    def node_poses(self) -> FloatArray:
        return np.asarray(self.graph.nodes, dtype=np.float64).reshape(-1, 3)

    def trajectory(self) -> FloatArray:
        """Every pose given to :meth:`add`, on the current graph (T, 3)."""
        if not self._traj_node:
            return np.zeros((0, 3))
        est = self.node_poses()
        return np.asarray(
            compose(est[np.asarray(self._traj_node)], np.asarray(self._traj_rel)), dtype=np.float64
        )

    def render_nodes(self, spec: GridSpec | None = None) -> OccupancyGrid:
        """The map traced from the nodes' scans at their current estimates (the live re-render)."""
        return render(
            self.node_poses(),
            self._scans,
            self.mapping,
            _grown(spec, self.node_poses(), self._scans, self.mapping),
        )

    def render_all(self, spec: GridSpec | None = None) -> OccupancyGrid:
        """The map traced from every scan given to :meth:`add` at its optimised pose (the final map)."""
        if not self.keep_scans:
            return self.render_nodes(spec)
        traj = self.trajectory()
        return render(traj, self._traj_scan, self.mapping, _grown(spec, traj, self._traj_scan, self.mapping))

    def count_outliers(self) -> int:
        """Loop edges whose residual at the current solution exceeds three times the kernel's scale."""
        x, i, j, z, info, robust = self.graph.arrays()
        if not robust.any():
            return 0
        r = residuals(x, i[robust], j[robust], z[robust])
        chi = np.sqrt(np.einsum("ea,eab,eb->e", r, info[robust], r))
        return int((chi > 3.0 * self.cfg.kernel_delta).sum())

    def choose(self, filter_poses: ArrayLike) -> tuple[FloatArray, bool]:
        """The run's final trajectory: the optimised one, unless the map it draws is less consistent with
        the scans than the map of the filter's own trajectory ``filter_poses`` (T, 3) (the scans given to
        :meth:`add`, in order); returns it and whether it is the graph's.

        A truth-free guard (:func:`~mazebot.slam.submaps.scan_consistency`): closures that bend a
        locally sharp trajectory (a false match the kernel did not stop, edges weighted wrongly) leave
        doubled walls, which this measure sees.
        """
        fp = np.asarray(filter_poses, dtype=np.float64).reshape(-1, 3)
        if not self.stats.optimizations or fp.shape[0] != len(self._traj_scan):
            return fp, False
        traj = self.trajectory()
        self.stats.consistency_filter_m = scan_consistency(fp, self._traj_scan, self.mapping)
        self.stats.consistency_graph_m = scan_consistency(traj, self._traj_scan, self.mapping)
        keep = not (self.stats.consistency_graph_m > self.stats.consistency_filter_m)
        self.stats.graph_kept = keep
        return (traj, True) if keep else (fp, False)

    def finish(self) -> None:
        """The end of a run: search what is left, solve once more if anything changed, count outliers."""
        self.step(optimize=False)
        if self._pending:
            self.optimize()
        self.stats.outliers = self.count_outliers()

    def summary(self) -> dict[str, Any]:
        out = self.stats.as_dict()
        out["config"] = {
            k: (v.value if hasattr(v, "value") else v) for k, v in dataclasses.asdict(self.cfg).items()
        }
        return out


def _grown(
    spec: GridSpec | None, poses: FloatArray, scans: list[LocalScan], mapping: MappingConfig
) -> GridSpec | None:
    """``spec``, grown (in whole ``grow_step_m`` steps, cells kept aligned) to hold what the scans saw."""
    if spec is None:
        return None
    from .mapping import grown_spec
    from .submaps import scan_extent

    x0, x1, y0, y1 = scan_extent(poses, scans, mapping.max_range_m)
    g = grown_spec(spec, x0 - 0.5, x1 + 0.5, y0 - 0.5, y1 + 0.5, mapping.grow_step_m)
    return spec if g is None else g


def adopt(slam: Any, grid: OccupancyGrid, pose: ArrayLike) -> None:
    """Give the filter a corrected map and pose (after :meth:`LoopClosure.optimize`): the likelihood
    field is rebuilt on ``grid``, and the particle cloud moves rigidly so its estimate lands on ``pose``.

    ``slam`` is a full-SLAM :class:`~mazebot.slam.slam.Slam` (typed loosely: this module does not import
    the filter); its pose is set the way its own updates set it.
    """
    p = np.asarray(pose, dtype=np.float64).reshape(3).copy()
    slam.grid = grid
    if slam.field is not None:
        slam.field.rebuild(grid)
    slam.cloud.move(slam.pose, p)
    slam._set_pose(p)


def feed(
    back: LoopClosure,
    slam: Any,
    pose: ArrayLike,
    scan: LocalScan,
    *,
    weak: bool = False,
    max_matches: int | None = None,
    min_shift_m: float = 0.0,
    min_shift_rad: float = 0.0,
) -> Correction | None:
    """One filter update through the back end, as the offline run and the SLAM node both do it: ``pose``
    and ``scan`` become a node unless the filter is lost (a lost filter holds its pose on odometry and
    maps nothing); the pending work runs (:meth:`LoopClosure.step`, at most ``max_matches`` matches); and
    with ``LoopClosureConfig.correct_filter`` a correction is handed to the filter (:func:`adopt`, on the
    map re-rendered from the nodes' scans; that time is added to the closure's ``optimize_time``).

    ``weak``: the filter jumped since its last update (``Slam.jumps``, :meth:`LoopClosure.add`). A
    correction that would move the filter's pose by at most ``min_shift_m`` and ``min_shift_rad`` is not
    handed back (:meth:`LoopClosure.decline`; 0, 0: every one is), nor, with ``handback_guard``, one that
    does not sharpen the map round the robot (:meth:`LoopClosure.sharpens`). Returns the correction
    handed to the filter, None when there was none (or it was not handed back).
    """
    if slam.lost:
        back.untracked()
    else:
        back.add(pose, scan, weak=weak)
    corr = back.step(max_matches=max_matches)
    if corr is None or not back.cfg.correct_filter:
        return None
    to = corr.apply(slam.pose)
    if (min_shift_m > 0 or min_shift_rad > 0) and (
        math.hypot(to[0] - slam.pose[0], to[1] - slam.pose[1]) <= min_shift_m
        and abs(math.remainder(to[2] - slam.pose[2], 2 * math.pi)) <= min_shift_rad
    ):
        back.decline(corr)
        return None
    if back.cfg.handback_guard and not back.sharpens():
        back.decline(corr)
        back.stats.corrections_declined += 1
        return None
    t1 = time.perf_counter()
    adopt(slam, back.render_nodes(slam.grid.spec if slam.grid is not None else None), to)
    back.adopted()
    back.stats.corrections += 1
    back.stats.optimize_seconds[-1] += time.perf_counter() - t1  # a closure's time includes the re-render
    return corr
