# Candidate stage 5 of the bundled network's recipe: continue the stage-4 network (configs/hard_stage4.yaml) on a
# broader mix, so that it keeps the path-first families and the maneuvers at the limits and learns the
# scenes drawn the way streets look: 50,000 train-hard scenarios (59 %), 23,000 city street windows through
# the conservative window with resolution, rotation, clutter-density and sensor-noise randomization (27 %),
# and 12,000 random_path worlds (14 %: smooth paths through free-form clutter, no family's shape).
# Validation: 700 val-mix + 300 city windows, so the best epoch is chosen on both.
#   nnws generate --mix train-hard --seed 7007 --n 50000 --out data/train-hard-50k
#   nnws generate --mix train-city --seed 9009 --n 12000 --shard-size 500 --out data/train-city-a
#   nnws generate --mix train-city --seed 9010 --n 8000 --shard-size 500 --out data/train-city-b
#   nnws generate --mix train-city --seed 9011 --n 3000 --shard-size 500 --out data/train-city-c
#   nnws generate --categories random_path --seed 7008 --n 12000 --out data/random-path-12k
#   nnws generate --merge data/train-hard-50k data/train-city-a data/train-city-b data/train-city-c data/random-path-12k \
#       --out data/train-broad
#   nnws generate --mix val-mix --seed 6006 --n 700 --out data/val-mix-700
#   nnws generate --mix train-city --seed 10012 --n 300 --shard-size 300 --out data/val-city-300
#   nnws generate --merge data/val-mix-700 data/val-city-300 --out data/val-broad
#   nnws train --config configs/broad_stage5.yaml --out runs/broad5
# The city windows take most of the time (about 5-7 a second on one core); the rest takes minutes.
# Not bundled: best epoch 15 of 40 (56.5 min, 2 threads); with the planner's order of hypotheses it gains on
# the city split (network-only 79.4 % against 74.9 %) and loses on test (97.4 against 97.8 %) and hard
# (82.2 against 83.7 %; any of 4: 84.8 against 87.7 %), docs/training.md, "Fine-tuning every weight on the broader mix".
data:
  train: data/train-broad
  val: data/val-broad
  train_limit: null
  val_limit: 1000
  workers: 2
  cache_dir: data/cache
network:                     # the bundled network's architecture (unchanged: K = 4, same inference cost)
  depth: 3
  width: 32
  hidden: 256
  use_sdf: false
  patch: 4
  hypotheses: 4
loss:
  gamma: 0.1
  samples: 1024
  collision_stride: 8
  discs: 8
  sdf_weight: 1.0
  sdf_margin: 0.05
  wta_epsilon: 0.02
  score_weight: 0.75
  select_samples: 256
  score_target: loss
  score_samples: 256
training:
  seed: 17
  epochs: 40
  batch_size: 128
  lr: 1.0e-4
  lr_schedule: cosine
  lr_min: 3.0e-6
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 70
  threads: 2
  init_from: runs/hard4/best.pt   # stage 4 (configs/hard_stage4.yaml)
  init_noise: 0.0
