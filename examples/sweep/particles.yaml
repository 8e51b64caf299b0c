# How does the particle count of the SLAM filter change completion and trajectory error?
# 3 generated 4x4 mazes × 3 particle counts × 1 repeat = 9 explores.
#   mazebot sweep examples/sweep/particles.yaml --out runs/sweep-particles
job: explore
worlds:
  - maze: {seeds: [1, 2, 3], size: 4x4}
params:
  particles: [50, 150, 300]
repeats: 1
seed: 0
timeout_s: 900     # wall-clock limit of one cell; its process group is killed past it
max_sim_s: 600     # simulated-time limit of one explore
