"""Wheel odometry and gyrodometry (pure core in ``wheel``; ``logs`` reads LCM logs and imports lazily)."""
