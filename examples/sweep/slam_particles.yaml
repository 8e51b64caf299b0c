# Offline SLAM on two recorded MBot logs: how do the particle count and the sensor model change the
# trajectory error (ATE against motion capture) and the update time?
# 2 logs × 3 particle counts × 2 sensor models × 1 repeat = 12 runs of `mazebot slam`.
#   mazebot sweep examples/sweep/slam_particles.yaml --out runs/sweep-slam
# Paths are relative to this file: the shared data set lives beside the repository (../shared/data).
job: slam
logs:
  - ../../../shared/data/mbot-logs/drive_square_no_slam.log
  - ../../../shared/data/mbot-logs/lcmlog-2017-12-08.log
params:
  particles: [50, 150, 300]
  sensor_model: [field, endpoint]
repeats: 1
seed: 0
timeout_s: 300
