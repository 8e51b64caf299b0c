"""``mazebot odom LOG --out DIR [--gyro]``: wheel odometry / gyrodometry of a log, and its ATE.

Writes ``DIR/trajectory.tum`` (one pose per encoder message), ``DIR/summary.json`` and, when the log has
TRUE_POSE, ``DIR/truth.tum``: the ground truth interpolated at the trajectory's times (within its span),
so that ``evo_ape tum DIR/truth.tum DIR/trajectory.tum --align`` associates every pose exactly and
reports the same RMSE as ``summary.json`` (``ate_m.rmse``).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from ..channels import ODOMETRY, TRUE_POSE
from ..errors import ConfigError
from ..geometry import interpolate_poses
from ..io.atomic import atomic_write_json
from ..io.odometry_log import odometry_track, pose_channel
from ..io.tum import write_tum
from ..metrics import AteResult, ate
from ..odometry.wheel import GyrodometryConfig
from ._common import finite_float


def _ate_dict(r: AteResult) -> dict[str, Any]:
    return {"rmse": r.rmse_m, "mean": r.mean_m, "median": r.median_m, "max": r.max_m, "n": r.n}


def truth_at(t_est: np.ndarray, t_ref: np.ndarray, ref: np.ndarray, max_gap_s: float = 0.1
             ) -> tuple[np.ndarray, np.ndarray]:
    """The reference interpolated at the estimate times :func:`mazebot.metrics.ate` pairs: (times, poses).

    Same rule as :func:`mazebot.metrics.associate`: inside the reference's span and within ``max_gap_s``
    of a reference sample (motion-capture drop-outs are left out rather than bridged).
    """
    inside = (t_est >= t_ref[0]) & (t_est <= t_ref[-1])
    idx = np.clip(np.searchsorted(t_ref, t_est), 1, len(t_ref) - 1)
    gap = np.minimum(np.abs(t_est - t_ref[idx - 1]), np.abs(t_ref[idx] - t_est))
    keep = inside & (gap <= max_gap_s)
    return t_est[keep], interpolate_poses(t_est[keep], t_ref, ref)


def run_odom(log: str | Path, out: str | Path, gyro: GyrodometryConfig | None = None,
             time_base: str = "utime") -> dict[str, Any]:
    """Compute odometry of ``log``, write the artifacts in ``out`` and return the summary."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: exists and is not a directory")
    if time_base not in ("utime", "log"):
        raise ConfigError(f"--time-base must be utime or log, got {time_base!r}")
    tb: Any = time_base
    tr = odometry_track(log, gyro, time_base=tb)
    out.mkdir(parents=True, exist_ok=True)
    write_tum(out / "trajectory.tum", tr.t_s, tr.poses)
    summary: dict[str, Any] = {
        "log": str(log),
        "variant": tr.variant,
        "robot": dataclasses.asdict(tr.params),
        "gyrodometry": None if gyro is None else dataclasses.asdict(gyro),
        "time_base": time_base,
        "steps": tr.steps,
        "gyro_steps": tr.gyro_steps,
        "final_pose": [float(v) for v in tr.poses[-1]],
        "ate_m": None,
        "logged_odometry_ate_m": None,
    }
    t_ref, ref = pose_channel(log, TRUE_POSE, tb)
    if len(t_ref) >= 2:
        tt, truth = truth_at(tr.t_s, t_ref, ref)
        write_tum(out / "truth.tum", tt, truth)
        summary["ate_m"] = _ate_dict(ate(tr.t_s, tr.poses, t_ref, ref))
        t_od, od = pose_channel(log, ODOMETRY, tb)
        if len(t_od) >= 2:
            summary["logged_odometry_ate_m"] = _ate_dict(ate(t_od, od, t_ref, ref))
        summary["evo_check"] = f"evo_ape tum {out / 'truth.tum'} {out / 'trajectory.tum'} --align"
    atomic_write_json(out / "summary.json", summary)
    return summary


def register(sub: Any) -> None:
    p = sub.add_parser("odom", help="wheel odometry / gyrodometry of an LCM log, with ATE against TRUE_POSE")
    p.add_argument("log", help="LCM log with MBOT_ENCODERS (2017 or current type)")
    p.add_argument("--out", required=True, help="output directory (trajectory.tum, truth.tum, summary.json)")
    p.add_argument("--gyro", action="store_true", help="gyrodometry (seed §II-A-3) with MBOT_IMU")
    p.add_argument("--threshold", type=finite_float, default=GyrodometryConfig().threshold_rad_s,
                   help="gyrodometry switch threshold, rad/s (default %(default)s)")
    p.add_argument("--time-base", choices=("utime", "log"), default="utime",
                   help="stamp poses with message utime (default) or move them onto the log clock")
    p.set_defaults(func=cmd_odom)


def cmd_odom(args: argparse.Namespace) -> int:
    if args.threshold < 0:
        raise ConfigError(f"--threshold must be >= 0, got {args.threshold}")
    gyro = GyrodometryConfig(threshold_rad_s=args.threshold) if args.gyro else None
    s = run_odom(args.log, args.out, gyro, args.time_base)
    mode = "gyrodometry" if gyro else "wheel odometry"
    print(f"{mode}: {s['steps']} steps ({s['variant']} encoders), gyro used on {s['gyro_steps']}")
    if s["ate_m"] is not None:
        line = f"ATE (SE(2)-aligned) vs {TRUE_POSE}: {s['ate_m']['rmse']:.4f} m RMSE over {s['ate_m']['n']} poses"
        if s["logged_odometry_ate_m"] is not None:
            line += f"; logged {ODOMETRY}: {s['logged_odometry_ate_m']['rmse']:.4f} m"
        print(line)
    else:
        print(f"no {TRUE_POSE} in the log: no ATE")
    print(f"wrote {Path(args.out) / 'trajectory.tum'}, {Path(args.out) / 'summary.json'}")
    return 0
