# Leave-one-family-out networks (nnws ablate --studies generalization): the bundled network's architecture
# and loss (configs/hard_stage4.yaml), trained from scratch (never from the bundled weights, which saw every
# family) on train-city-hard without the held-out family. The study replaces the data paths, sets
# max_minutes from --budget-min, seed from --seed and init_from to null; epochs only bound the run.
#   nnws ablate --studies generalization --families u_turn,city --budget-min 20 --out results/generalization
data:
  train: replaced-per-family
  val: replaced-per-family
  train_limit: null
  val_limit: 200
  workers: 2
  cache_dir: null
network:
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
  seed: 0
  epochs: 1000
  batch_size: 128
  lr: 5.0e-4
  lr_schedule: constant
  grad_clip: 10.0
  checkpoint_every: 50
  max_minutes: 20
  threads: 2
  init_from: null
