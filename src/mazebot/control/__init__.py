"""Motion control: wheel-velocity PID (the firmware's loop) and the path follower (pure core, no LCM)."""
