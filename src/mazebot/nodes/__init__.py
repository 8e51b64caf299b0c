"""Bus adapters, one per layer: subscribe -> core -> publish. The only place LCM meets the core.

A node is a class constructed with a :class:`~mazebot.runner.NodeContext` (bus, clock, scheduler) and
its typed config. It subscribes to its inputs in ``__init__`` and registers its periodic work with
``ctx.scheduler.every(period_s, callback)``; it stamps messages with ``ctx.clock.now_utime()``. The same
node runs in a lockstep simulation (:class:`~mazebot.runner.Lockstep`, ``memq://``) and on a robot
(wall clock, ``udpm://``).
"""
