"""The MBot simulator's core: worlds, maze generator, robot physics, motors, sensors, lidar, firmware.

Pure numpy/numba, no LCM (the bus adapter is :mod:`mazebot.nodes.sim_node`). The pieces:

* :mod:`.world` — :class:`~.world.World`: a truth occupancy grid, a start pose and (for generated mazes) the
  maze's metadata, loaded from any ``.map`` or PGM+YAML with an optional JSON sidecar.
* :mod:`.maze` — the seeded maze generator (perfect maze, loops, exit gap, thick walls).
* :mod:`.collision` — the robot disc against the grid (numba).
* :mod:`.motors` — PWM duty -> wheel speed (seed Table II truth), first-order lag, noise, slip.
* :mod:`.robot` — physics state and the fixed-step exact-arc integrator with collision handling (numba).
* :mod:`.sensors` — quantised encoders and the gyro (MBot IMU).
* :mod:`.lidar` — the RPLidar A1 model and the grid ray caster (numba).
* :mod:`.firmware` — the MBot microcontroller: command modes, timeout, wheel velocity control.
* :mod:`.drive` — scripted open-loop drives (square, line, spin).
* :mod:`.simulator` — :class:`~.simulator.Simulator`, all of the above advanced in lockstep.
"""
