# A smoke run: a few hundred scenarios, one epoch, a small network (tests, and checking a setup).
#   nnws generate --out data/smoke/train --n 300 --seed 901
#   nnws generate --out data/smoke/val --n 100 --seed 902
#   nnws train --config configs/smoke.yaml --out runs/smoke
#   torchrun --nproc_per_node 2 -m nnwarmstart train --config configs/smoke.yaml --out runs/smoke_ddp
# Paths are relative to the working directory.
data:
  train: data/smoke/train
  val: data/smoke/val
  train_limit: 300
  val_limit: 100
  workers: 1
  cache_dir: null            # nothing kept between runs
network:
  depth: 3
  width: 8
  hidden: 32
  use_sdf: false
  patch: 4
loss:
  gamma: 0.1
  samples: 256
  collision_stride: 8
  discs: 8
  sdf_weight: 1.0
  sdf_margin: 0.05
training:
  seed: 0
  epochs: 1
  batch_size: 32             # a multiple of the number of processes
  lr: 5.0e-4
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: null
  threads: 1
