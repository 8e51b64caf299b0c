"""``mazebot node NAME [--lcm-url URL] [flags]``: one node of the stack as its own program on an LCM bus.

NAME is one of ``sim``, ``odometry``, ``slam``, ``planner``, ``controller``, ``explore``; each replaces the
MBot service of the same role (``mbot_slam``, ``motion_planning_server``, ``mbot_motion_controller``,
``exploration``; ``sim`` stands in for the firmware bridge and the lidar driver). The node runs on the wall
clock until SIGTERM or Ctrl-C (exit 0), says what it waits for, and holds the robot when its inputs go stale
(:mod:`mazebot.nodes.processes`, :mod:`mazebot.nodes.host`). ``mazebot node slam`` takes ``mbot_slam``'s
flags with their meaning and mode numbers (:mod:`mazebot.nodes.mbot_slam`).
"""

from __future__ import annotations

import argparse
from typing import Any

from ..argtypes import finite_float, fraction, nonneg_int, positive_float, positive_int
from ..errors import ConfigError
from .maze import maze_size

NODES = ("sim", "odometry", "slam", "planner", "controller", "explore")
# slam.config.MBOT_LIDAR_STAMP_LATENCY_S, spelled here so --help imports no library
MBOT_LIDAR_LATENCY_S = 0.059
# channels.DEFAULT_ROBOT_URL (spelled here: --help imports nothing)
DEFAULT_URL = "udpm://239.255.76.67:7667?ttl=0"


def _url(p: argparse.ArgumentParser) -> None:
    p.add_argument("--lcm-url", default=DEFAULT_URL, help=f"LCM URL (default {DEFAULT_URL})")
    p.add_argument("--max-s", type=positive_float, default=None, help="stop after this many seconds (tests)")


def register(sub: Any) -> None:
    p = sub.add_parser(
        "node",
        help="run one node (sim, odometry, slam, planner, controller, explore) as its own "
        "process on an LCM bus",
        description="Run one node of the stack on an LCM bus on the wall "
        "clock, beside the MBot's own services or the other mazebot nodes. Stops on SIGTERM/Ctrl-C.",
    )
    ns = p.add_subparsers(dest="node", metavar="NAME", required=True)

    s = ns.add_parser(
        "sim",
        help="a virtual MBot: firmware bridge + lidar driver channels, and TRUE_POSE",
        description="Listens on MBOT_VEL_CMD, MBOT_MOTOR_VEL_CMD, MBOT_MOTOR_PWM_CMD; publishes "
        "MBOT_ENCODERS, MBOT_IMU, MBOT_MOTOR_VEL (firmware rate), LIDAR (~8 Hz), TRUE_POSE and SIM_STATUS.",
    )
    w = s.add_argument_group("world (one of)")
    w.add_argument("--world", metavar="FILE", help="a .map or ROS .yaml world")
    w.add_argument(
        "--start", type=finite_float, nargs=3, metavar=("X", "Y", "THETA"), help="start pose (with --world)"
    )
    w.add_argument(
        "--maze", type=nonneg_int, metavar="SEED", help="a generated maze, as mazebot explore --maze"
    )
    w.add_argument("--size", type=maze_size, default=None, metavar="WxH", help="maze cells (default 5x5)")
    w.add_argument("--cell-m", type=positive_float, default=0.5, help="maze cell side, metres (default 0.5)")
    w.add_argument("--loops", type=fraction, default=0.0, help="fraction of extra openings")
    w.add_argument("--exit", action="store_true", help="give the maze an exit")
    s.add_argument("--seed", type=nonneg_int, default=0, help="noise seed (default 0)")
    s.add_argument("--ideal", action="store_true", help="the ideal robot (no noise)")
    s.add_argument(
        "--noise", default=None, metavar="FILE.yaml", help="a noise profile (default: the realistic one)"
    )
    _url(s)

    o = ns.add_parser("odometry", help="MBOT_ENCODERS (+ MBOT_IMU) -> MBOT_ODOMETRY (gyrodometry)")
    o.add_argument("--wheels-only", action="store_true", help="wheel odometry, no gyro")
    o.add_argument(
        "--output-channel",
        default="MBOT_ODOMETRY",
        help="where poses go (default MBOT_ODOMETRY; on a real MBot the firmware publishes it too)",
    )
    _url(o)

    sl = ns.add_parser(
        "slam",
        help="SLAM with mbot_slam's flags: LIDAR + MBOT_ODOMETRY -> SLAM_POSE, SLAM_MAP",
        description="mbot_slam's modes: 0 mapping only, 1 action only, 2 localization only, 3 full "
        "SLAM (default), 99 idle; switched by MBOT_SYSTEM_RESET.",
    )
    sl.add_argument(
        "--num-particles", type=positive_int, default=None, help="particles (default: SLAM's, 300)"
    )
    sl.add_argument("--hit-odds", type=positive_int, default=None, help="log-odds added on a hit (default 3)")
    sl.add_argument(
        "--miss-odds", type=nonneg_int, default=None, help="log-odds removed on a miss (default 1)"
    )
    m = sl.add_mutually_exclusive_group()
    m.add_argument("--mapping-only", action="store_true", help="mode 0: map on the odometry's poses")
    m.add_argument("--action-only", action="store_true", help="mode 1: the odometry's pose, no map")
    m.add_argument("--localization-only", action="store_true", help="mode 2: localize on --map")
    m.add_argument(
        "--listen-for-mode", action="store_true", help="start idle (99); wait for MBOT_SYSTEM_RESET"
    )
    sl.add_argument(
        "--map",
        default=None,
        metavar="FILE",
        help="localization's map; in modes 0 and 3 the map is saved here at each SLAM_MAP",
    )
    sl.add_argument(
        "--random-initial-pos", action="store_true", help="localization: start spread over the map"
    )
    sl.add_argument("--use-optitrack", action="store_true", help="the map frame is TRUE_POSE's (start there)")
    sl.add_argument(
        "--resume",
        action="store_true",
        help="start from --map and its pose sidecar (a restart; the launcher adds it on respawn)",
    )
    sl.add_argument(
        "--lidar-latency",
        type=float,
        default=MBOT_LIDAR_LATENCY_S,
        metavar="S",
        help="how long before its stamp a lidar revolution ends, seconds (default %(default)s: the "
        "MBot driver, measured; 0 for a log whose stamps are the scans' own)",
    )
    sl.add_argument(
        "--odometry-channel",
        default="MBOT_ODOMETRY",
        help="pose input (default MBOT_ODOMETRY; the 2017 logs: ODOMETRY)",
    )
    sl.add_argument(
        "--odometry-extrapolation",
        type=float,
        default=0.05,
        metavar="S",
        help="process a scan up to this far past the newest odometry at once, on the odometry carried on "
        "at its last velocity, instead of waiting for the next sample, seconds (default %(default)s: "
        "one 25 Hz firmware period and a margin; 0: wait)",
    )
    sl.add_argument(
        "--sync-clocks",
        action="store_true",
        help="put the odometry on the lidar's clock from arrival times, as mazebot slam does offline "
        "(logs stamped on two machines, e.g. the 2017 logs played by lcm-logplayer; an MBot has one clock)",
    )
    sl.add_argument(
        "--odometry-lag",
        type=float,
        default=0.0,
        metavar="S",
        help="odometry stamps are this late, seconds (moved by -S, as mazebot slam --sync S; default 0)",
    )
    sl.add_argument(
        "--loop-closure",
        action="store_true",
        help="full SLAM: the loop-closing back end, live; a solution moving the pose over 5 cm or 0.05 rad "
        "goes to the filter, is published at once and announced as a relocalization (SLAM_STATUS 1 then "
        "3); default off",
    )
    sl.add_argument("--seed", type=nonneg_int, default=0, help="filter seed (default 0)")
    sl.add_argument(
        "--timing",
        default=None,
        metavar="OUT.json",
        help="at exit, write each processed scan's times (decode, wait, update, publish) here",
    )
    _url(sl)

    pl = ns.add_parser(
        "planner", help="PATH_REQUEST (and PLAN_REQUEST) + SLAM_MAP + SLAM_POSE -> CONTROLLER_PATH"
    )
    _url(pl)
    c = ns.add_parser("controller", help="CONTROLLER_PATH + MBOT_ODOMETRY + SLAM_POSE -> MBOT_VEL_CMD")
    c.add_argument(
        "--stale-s",
        type=positive_float,
        default=0.5,
        help="hold still when the pose is this old, s (default 0.5)",
    )
    _url(c)
    e = ns.add_parser("explore", help="SLAM_MAP + SLAM_POSE -> goals, EXPLORATION_STATUS")
    e.add_argument("--escape", action="store_true", help="once the maze is known, leave it through its exit")
    _url(e)
    p.set_defaults(func=cmd_node)


def cmd_node(args: argparse.Namespace) -> int:
    from ..nodes.host import NodeHost

    url = args.lcm_url
    if url.startswith("udpm://") and "ttl=" not in url:
        url += ("&" if "?" in url else "?") + "ttl=0"  # keep multicast on this host unless told otherwise
    host = NodeHost(args.node, url)
    host.install_signals()
    try:
        build = {
            "sim": _sim,
            "odometry": _odometry,
            "slam": _slam,
            "planner": _planner,
            "controller": _controller,
            "explore": _explore,
        }[args.node]
        node = build(host, args)
        if host.stopping:
            return 0
        rc = host.run(max_s=args.max_s or float("inf"), stop=getattr(node, "finished", lambda: False))
        if getattr(args, "timing", None):
            node.latency.write(args.timing)
        return rc
    finally:
        host.restore_signals()


def _sim(host: Any, args: argparse.Namespace) -> Any:
    import numpy as np

    from ..nodes.sim_node import SimNode
    from ..sim.noise import choose_profile
    from ..sim.simulator import SimConfig
    from .explore import build_world

    args.escape = False
    if (args.maze is None) == (args.world is None):
        raise ConfigError("node sim: give exactly one of --maze SEED or --world FILE")
    world = build_world(args)
    cfg = choose_profile(args.ideal, args.noise).apply(SimConfig())
    seed = int(np.random.SeedSequence(args.seed).generate_state(1)[0])
    node = SimNode(host.ctx, world, cfg, seed)
    s = world.start
    host.say(
        f"virtual MBot in {world.name}, start ({s.x:.3f}, {s.y:.3f}, {s.theta:.3f}); lidar "
        f"{cfg.lidar.rate_hz:g} Hz, firmware {cfg.firmware_hz:g} Hz, on {host.url}"
    )
    return node


def _odometry(host: Any, args: argparse.Namespace) -> Any:
    from ..nodes.odometry_node import OdometryNode, OdometryNodeConfig

    host.watch("MBOT_ENCODERS", 0.5)
    host.watch("MBOT_IMU", 0.5, required=False)
    return OdometryNode(
        host.ctx, OdometryNodeConfig(gyrodometry=not args.wheels_only, output_channel=args.output_channel)
    )


def _slam(host: Any, args: argparse.Namespace) -> Any:
    from dataclasses import replace

    from ..nodes.mbot_slam import MbotSlamNode, MbotSlamOptions
    from ..nodes.slam_node import SlamNodeConfig
    from ..slam.config import LoopClosureConfig, SlamConfig

    if args.timing:
        from ..io.outputs import output_file

        output_file(args.timing, "--timing", (".json",))
    mode = (
        0
        if args.mapping_only
        else 1
        if args.action_only
        else 2
        if args.localization_only
        else 99
        if args.listen_for_mode
        else 3
    )
    opts = MbotSlamOptions(
        mode=mode,
        map_file=args.map,
        random_initial_pos=args.random_initial_pos,
        use_optitrack=args.use_optitrack,
        resume=args.resume,
    )
    if not 0.0 <= args.lidar_latency < 1.0:
        raise ConfigError(f"--lidar-latency {args.lidar_latency}: expected seconds in [0, 1)")
    if not 0.0 <= args.odometry_extrapolation < 1.0:
        raise ConfigError(
            f"--odometry-extrapolation {args.odometry_extrapolation}: expected seconds in [0, 1)"
        )
    if not abs(args.odometry_lag) < 5.0:
        raise ConfigError(f"--odometry-lag {args.odometry_lag}: expected seconds, finite and under 5")
    slam = SlamConfig()
    slam = slam.replace(lidar=replace(slam.lidar, stamp_latency_s=args.lidar_latency))
    if args.hit_odds is not None or args.miss_odds is not None:
        mapping = replace(
            slam.mapping,
            **({"hit_odds": args.hit_odds} if args.hit_odds is not None else {}),
            **({"miss_odds": args.miss_odds} if args.miss_odds is not None else {}),
        )
        slam = slam.replace(mapping=mapping)
    # The pose first: the map and particles after it, the odometry carried on a few ms if need be.
    cfg = SlamNodeConfig(
        particles=args.num_particles,
        seed=args.seed,
        slam=slam,
        odometry_channel=args.odometry_channel,
        odometry_extrapolation_s=args.odometry_extrapolation,
        sync_clocks=args.sync_clocks,
        odometry_lag_s=args.odometry_lag,
        publish_after_pose=True,
        loop_closure=LoopClosureConfig() if args.loop_closure else None,
    )
    host.watch("LIDAR", 1.0)
    host.watch(args.odometry_channel, 0.5)
    node = MbotSlamNode(host.ctx, cfg, opts, say=host.say)
    n = cfg.particles or slam.filter.particles
    host.say(f"mode {mode}, {n} particles, map file {opts.map_file or '(none)'}, on {host.url}")
    return node


def _planner(host: Any, args: argparse.Namespace) -> Any:
    from ..nodes.planner_node import PlannerNode, PlannerNodeConfig
    from ..nodes.processes import PLANNER_REQUESTS, driving_planner_config

    host.watch("SLAM_MAP", 5.0)
    host.watch("SLAM_POSE", 1.0)
    return PlannerNode(
        host.ctx, PlannerNodeConfig(planner=driving_planner_config(), request_channel=PLANNER_REQUESTS)
    )


def _controller(host: Any, args: argparse.Namespace) -> Any:
    from ..nodes.controller_node import ControllerNodeConfig
    from ..nodes.processes import WatchedControllerNode

    odom = host.watch("MBOT_ODOMETRY", args.stale_s)
    slam = host.watch("SLAM_POSE", args.stale_s, required=False)
    host.watch("CONTROLLER_PATH", float("inf"), required=False)
    # A new SLAM pose is acted on at once (its twist leaves with it), besides the 25 Hz loop.
    cfg = ControllerNodeConfig(tick_on_slam_pose=True)
    return WatchedControllerNode(host.ctx, cfg, odom, slam, stale_s=args.stale_s)


def _explore(host: Any, args: argparse.Namespace) -> Any:
    from ..nodes.processes import WatchedExplorationNode, exploration_config

    host.watch("SLAM_MAP", 5.0)
    slam = host.watch("SLAM_POSE", 1.0)
    return WatchedExplorationNode(host.ctx, exploration_config(args.escape), slam)
