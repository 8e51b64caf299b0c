"""mazebot: an autonomy stack for a small differential-drive LIDAR robot (MBot-compatible)."""

__version__ = "0.1.0"
