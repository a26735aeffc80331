# Data-parallel check (README "Training on several processes"): the same epochs on 1 and on 2 processes.
#   nnws generate --out data/ddp/train --n 5000 --seed 911
#   nnws generate --out data/ddp/val --n 1000 --seed 912
#   nnws train --config configs/ddp_check.yaml --out runs/ddp1
#   torchrun --standalone --nproc_per_node 2 -m nnwarmstart train --config configs/ddp_check.yaml --out runs/ddp2
# Paths are relative to the working directory. The network is the bundled one's (configs/default.yaml).
data:
  train: data/ddp/train
  val: data/ddp/val
  train_limit: null
  val_limit: 1000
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
  max_minutes: null
  threads: 1
