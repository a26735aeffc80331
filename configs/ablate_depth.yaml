# Recipe of the small per-depth models of `nnws ablate` study (2): the default recipe on a 20k-scenario
# subset for a short budget; `nnws ablate` replaces network.depth with each depth it compares.
data:
  train: data/train
  val: data/val
  train_limit: 20000
  val_limit: 300
  workers: 2
  cache_dir: data/cache
network:
  depth: 3
  width: 32
  hidden: 256
  use_sdf: false
  patch: 4
loss:
  gamma: 0.1
  samples: 1024
  collision_stride: 8
  discs: 8
  sdf_weight: 1.0
  sdf_margin: 0.05
training:
  seed: 0
  epochs: 4
  batch_size: 128
  lr: 5.0e-4
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 5
  threads: 1
