"""``mazebot explore``: the main job — explore an unknown maze, return home, optionally escape."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from ..argtypes import finite_float, fraction, nonneg_int, particle_count, positive_float
from ..errors import ConfigError
from .maze import maze_size

DEFAULT_MAZE_SIZE = (5, 5)


def register(sub: Any) -> None:
    p = sub.add_parser(
        "explore",
        help="explore a maze with the whole stack (sim, odometry, SLAM, planner, controller, exploration)",
        description="Runs simulator, odometry, SLAM, planner, controller and exploration as nodes on one "
        "bus. Writes OUT/run.log, OUT/summary.json, OUT/map.map and OUT/map.png. "
        "Exit code 0 when exploration completed, 1 when it failed, 2 for bad input.",
    )
    w = p.add_argument_group("world (one of)")
    w.add_argument("--maze", type=nonneg_int, metavar="SEED", help="a generated maze with this seed")
    w.add_argument(
        "--size",
        type=maze_size,
        default=None,
        metavar="WxH",
        help=f"maze cells (default {DEFAULT_MAZE_SIZE[0]}x{DEFAULT_MAZE_SIZE[1]})",
    )
    w.add_argument("--cell-m", type=positive_float, default=0.5, help="maze cell side, metres (default 0.5)")
    w.add_argument(
        "--loops", type=fraction, default=0.0, help="fraction of extra openings in a generated maze"
    )
    w.add_argument("--exit", action="store_true", help="give a generated maze an exit (implied by --escape)")
    w.add_argument("--world", metavar="FILE", help="a .map or ROS .yaml world (e.g. the shared arena maps)")
    w.add_argument(
        "--start",
        type=finite_float,
        nargs=3,
        metavar=("X", "Y", "THETA"),
        help="start pose in the world (metres, radians)",
    )
    p.add_argument("--escape", action="store_true", help="once the maze is known, leave it through its exit")
    p.add_argument("--out", default="runs/explore", help="output folder (default runs/explore)")
    p.add_argument(
        "--seed", type=nonneg_int, default=0, help="seed of the run's noise and filter (default 0)"
    )
    p.add_argument(
        "--particles",
        type=particle_count,
        default=None,
        help="SLAM particles, at most 100000 (default: SLAM's, 300)",
    )
    p.add_argument(
        "--max-sim-s",
        type=positive_float,
        default=900.0,
        help="watchdog: fail past this much sim time (default 900)",
    )
    p.add_argument("--realtime", action="store_true", help="pace the simulation to the wall clock")
    p.add_argument(
        "--speed",
        type=positive_float,
        default=None,
        metavar="X",
        help="pace the simulation at X times the wall clock (implies --realtime; default 1 with "
        "--view/--foxglove/--realtime)",
    )
    p.add_argument(
        "--view",
        action="store_true",
        help="serve the live viewer (runs in real time; the page stays up after the run until Ctrl-C)",
    )
    p.add_argument(
        "--control",
        action="store_true",
        help="with --view: the page drives the robot (keys W/S/A/D/Q/E, joystick, goal click, "
        "exploration pause/resume, SLAM mode, map reset)",
    )
    p.add_argument(
        "--host", default="127.0.0.1", help="viewer address (default 127.0.0.1: this machine only)"
    )
    p.add_argument("--port", type=nonneg_int, default=8765, help="viewer port (default 8765; 0 = any free)")
    p.add_argument(
        "--foxglove",
        action="store_true",
        help="serve a Foxglove WebSocket on 127.0.0.1 (needs the foxglove extra)",
    )
    p.add_argument(
        "--foxglove-port", type=nonneg_int, default=8766, help="its port (default 8766; 0 = any free)"
    )
    p.add_argument(
        "--lcm-url",
        default=None,
        help="run the nodes on this LCM bus on the wall clock (e.g. udpm://239.255.76.67:7667?ttl=0)",
    )
    p.add_argument(
        "--no-sim", action="store_true", help="with --lcm-url: do not run the simulator (a real robot)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument(
        "--loop-closure",
        action="store_true",
        help="the SLAM node's loop-closing back end, live (mazebot node slam --loop-closure; default off)",
    )
    p.add_argument(
        "--ideal",
        action="store_true",
        help="the ideal robot (exact wheels, no slip, no jitter; the simulator before issue 20)",
    )
    p.add_argument(
        "--noise",
        default=None,
        metavar="FILE.yaml",
        help="a noise profile for the simulated robot (default: the realistic one fitted to the 2017 logs)",
    )
    f = p.add_argument_group("faults (seeded by --seed)")
    f.add_argument(
        "--lidar-dropout", type=fraction, default=0.0, metavar="P", help="extra lidar ray dropout rate"
    )
    f.add_argument("--msg-loss", type=fraction, default=0.0, metavar="P", help="bus message loss rate")
    f.add_argument(
        "--slip", type=fraction, default=0.0, metavar="S", help="wheel slip std (fraction of travel)"
    )
    f.add_argument("--gyro-bias", type=finite_float, default=None, metavar="RAD_S", help="z-gyro bias, rad/s")
    f.add_argument(
        "--kidnap-at",
        type=positive_float,
        default=None,
        metavar="T",
        help="teleport the robot at sim time T (0.5 m sideways, a quarter turn)",
    )
    p.set_defaults(func=cmd_explore)


def maze_config(args: argparse.Namespace) -> Any:
    """The generated maze the arguments ask for (a :class:`~mazebot.sim.maze.MazeConfig`), or None for
    ``--world``; checked before anything is allocated: its grid size against the cap (with the memory it
    would take), its corridors against the robot and its planner, and a 1x1 maze's room to move.

    Raises:
        ConfigError: neither or both of --maze and --world, or a maze the robot cannot explore.
    """
    from ..sim.maze import MazeConfig

    if (args.maze is None) == (args.world is None):
        raise ConfigError("explore: give exactly one of --maze SEED or --world FILE")
    if args.world is not None:
        return None
    if args.start is not None:
        raise ConfigError("explore: --start goes with --world; a generated maze starts in its corner cell")
    cols, rows = args.size or DEFAULT_MAZE_SIZE
    try:
        cfg = MazeConfig(cols, rows, cell_m=args.cell_m, loops=args.loops, exit=args.exit or args.escape)
    except ConfigError as e:
        raise ConfigError(f"explore: {e}") from None
    _check_explorable(cfg, "explore: ", "--cell-m")
    return cfg


def _check_explorable(cfg: Any, prefix: str, option: str) -> None:
    """Refuse a maze (a :class:`~mazebot.sim.maze.MazeConfig`) whose corridors the planner cannot drive,
    or a 1x1 maze the robot cannot move in; ``option`` names what to change."""
    if (why := cfg.corridor_problem()) is not None:
        raise ConfigError(f"{prefix}{why} ({option})")
    if cfg.cols * cfg.rows > 1:
        return
    from ..exploration.config import ExplorerConfig  # only here: the exploration package loads numba

    min_travel = ExplorerConfig().min_travel_m
    if (room := cfg.room_to_move_m()) < min_travel:
        # The explorer calls a robot that can move less than min_travel_m "walled in" (FAILED), though it
        # sees the whole cell from the start (coverage 1.000); an arena seen whole, with room, completes.
        raise ConfigError(
            f"{prefix}a 1x1 maze of {cfg.cell_m:g} m cells leaves the robot {room:.2f} m of safe room to "
            f"move (the explorer needs {min_travel:g} m or calls it walled in): nothing to explore; use at "
            f"least 1x2 cells or {option} {_roomy_cell_m(cfg, min_travel):g}"
        )


def _maze_of(world: Any) -> Any:
    """The :class:`~mazebot.sim.maze.MazeConfig` a loaded world's sidecar describes, or None."""
    from ..sim.maze import MazeConfig

    m = world.maze
    if m is None:
        return None
    try:
        return MazeConfig(
            m.cols,
            m.rows,
            cell_m=m.cell_m,
            meters_per_cell=m.meters_per_cell,
            wall_cells=m.wall_cells,
            margin_m=m.margin_m,
        )
    except ConfigError:
        return None  # not one mazebot maze would draw (a hand-made sidecar): its map alone decides


def build_world(args: argparse.Namespace) -> Any:
    """The world the arguments name: a generated maze (:func:`maze_config`) or a map file."""
    import numpy as np

    from ..geometry import Pose2D
    from ..sim.maze import generate_maze
    from ..sim.world import load_world, world_from_maze

    cfg = maze_config(args)
    if cfg is None:
        world = load_world(args.world, None if args.start is None else Pose2D(*args.start))
        if (loaded := _maze_of(world)) is not None:  # a maze from mazebot maze, by its sidecar
            _check_explorable(loaded, f"explore: {args.world}: ", "mazebot maze --cell-m")
        return world
    maze = generate_maze(cfg, np.random.default_rng(args.maze))
    return world_from_maze(maze, seed=args.maze, name=f"maze {args.maze} ({cfg.cols}x{cfg.rows})")


def _roomy_cell_m(cfg: Any, min_travel_m: float) -> float:
    """The smallest cell side (whole grid cells) giving a 1x1 maze like ``cfg`` room to move."""
    import dataclasses

    n = cfg.grid_cells_per_maze_cell
    while dataclasses.replace(cfg, cell_m=n * cfg.meters_per_cell).room_to_move_m() < min_travel_m:
        n += 1
    return round(n * cfg.meters_per_cell, 6)


def _slam_config(args: argparse.Namespace) -> Any:
    """The SLAM node's settings the arguments ask for (None: the mission's default)."""
    if not args.loop_closure:
        return None
    from ..nodes.slam_node import SlamNodeConfig
    from ..slam.config import LoopClosureConfig

    return SlamNodeConfig(loop_closure=LoopClosureConfig())


def cmd_explore(args: argparse.Namespace) -> int:
    import sys

    maze_config(args)  # a maze the robot cannot explore is refused before anything loads or is written
    from ..io.outputs import output_dir
    from ..sim.noise import choose_profile
    from ..viewer.server import exposure_warning

    if args.no_sim and args.lcm_url is None:
        raise ConfigError("explore: --no-sim needs --lcm-url (the robot's bus)")
    if args.control and not args.view:
        raise ConfigError("explore: --control goes with --view (the controls are on the viewer's page)")
    if args.view and (warning := exposure_warning(args.host, args.control)):
        print(f"mazebot explore: {warning}", file=sys.stderr, flush=True)
    if args.lcm_url is not None and args.lcm_url.startswith("udpm://") and "ttl=" not in args.lcm_url:
        args.lcm_url += ("&" if "?" in args.lcm_url else "?") + "ttl=0"  # keep multicast on this host
    output_dir(args.out)  # exit 2 before anything runs, not a traceback and exit 1 at the first write
    noise = choose_profile(args.ideal, args.noise)
    world = build_world(args)
    from ..mission import ExploreConfig, FaultConfig, Mission
    from ..render import outcome_text

    faults = FaultConfig(
        lidar_dropout=args.lidar_dropout,
        msg_loss=args.msg_loss,
        slip_std=args.slip,
        gyro_bias_rad_s=args.gyro_bias,
        kidnap_at_s=args.kidnap_at,
    )
    cfg = ExploreConfig(
        world=world,
        out_dir=Path(args.out),
        escape=args.escape,
        max_sim_s=args.max_sim_s,
        seed=args.seed,
        particles=args.particles,
        realtime=args.realtime or args.view or args.foxglove or args.speed is not None,
        speed=args.speed or 1.0,
        view=args.view,
        port=args.port,
        host=args.host,
        control=args.control,
        hold_view=args.view,
        foxglove=args.foxglove,
        foxglove_port=args.foxglove_port,
        lcm_url=args.lcm_url,
        sim=not args.no_sim,
        progress=not args.quiet,
        faults=faults,
        noise=noise,
        slam=_slam_config(args),
    )
    mission = Mission(cfg)
    summary, code = mission.run()
    out = Path(args.out)
    ate = summary["slam_ate_m"]
    print(
        f"{summary['final_state']}"
        + (f" ({summary['reason']})" if summary["reason"] else "")
        + f": {outcome_text(summary)}, coverage {summary['coverage']:.3f}, "
        f"map accuracy {summary['map_accuracy']:.3f}, "
        f"collisions {summary['collisions']}, SLAM ATE {'n/a' if ate is None else f'{ate:.3f} m'}, "
        f"{summary['sim_time_s']:.0f} s sim in {summary['wall_time_s']:.1f} s "
        f"(x{summary['realtime_factor']:.1f})"
    )
    print(f"map: {out / 'map.png'}  summary: {out / 'summary.json'}  log: {out / 'run.log'}", flush=True)
    mission.hold_viewer()  # --view: the page keeps the final state until Ctrl-C
    if summary["interrupted"]:
        return 130
    return code
