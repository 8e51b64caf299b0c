# Robustness: how do wheel slip and a kidnapping (a teleport mid-run) change completion and SLAM error?
# 2 mazes × slip [0, 0.1] × kidnap_at [none, 30 s] × 1 repeat = 8 explores.
#   mazebot sweep examples/sweep/faults.yaml --out runs/sweep-faults
job: explore
worlds:
  - maze: {seeds: [1, 2], size: 4x4}
params:
  particles: [150]
faults:
  slip: [0, 0.1]            # wheel slip std, fraction of travel
  kidnap_at: [null, 30]     # null: no kidnapping (the flag is left out)
repeats: 1
seed: 0
timeout_s: 900
max_sim_s: 600
