# Stage 5 of the bundled network's recipe: stage 4 (configs/hard_stage4.yaml) grown by four hypotheses
# and twice the head's width, trained on the broader mix of configs/broad_stage5.yaml (its header has the
# data commands: train-hard, city street windows, random_path worlds) with half of every batch mirrored.
# Stage 4's own units are held fixed (training.freeze_init), so its four hypotheses and their scores are
# kept as they were; the added units read its features and give four hypotheses for the new scenes, and
# the planner orders all eight by score and by a check of their footprints against the map.
#   nnws train --config configs/broad_stage5k8.yaml --out runs/broad5k8
#   cp runs/broad5k8/final.pt nnwarmstart/data/planner_default.pt      (the last epoch: the bundled weights)
# Measured: 20 epochs in 51.9 min on 2 CPU threads; network-only (planner's order) test 98.6 %, hard 85.0 %
# (any of 8: 89.0 %; the first four are stage 4's, 87.7 %), city 81.4 % (docs/training.md, "The bundled weights").
data:
  train: data/train-broad
  val: data/val-broad
  train_limit: null
  val_limit: 1000
  workers: 2
  cache_dir: data/cache
network:                     # stage 4 widened (hidden 256 -> 512) with four more hypotheses (K 4 -> 8)
  depth: 3
  width: 32
  hidden: 512                # twice the bundled head: the bundled network widened (same paths at the start)
  use_sdf: false
  patch: 4
  hypotheses: 8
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
  seed: 29
  epochs: 20
  batch_size: 128
  lr: 2.0e-4                 # only the new units and hypotheses learn
  lr_schedule: cosine
  lr_min: 3.0e-6
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 70             # 20 epochs took 51.5 min on 2 CPU threads
  threads: 2
  init_from: runs/hard4/best.pt   # stage 4 (configs/hard_stage4.yaml)
  init_noise: 0.1            # the added hypotheses start as perturbed copies of the stored four
  mirror: 0.5                # half of each batch mirrored across the car's axis
  freeze_init: true          # stage 4's own units stay as they were: its four hypotheses and scores are kept
