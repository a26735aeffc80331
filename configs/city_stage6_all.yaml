# Stage 6 with every weight free: stage 5 (configs/broad_stage5k8.yaml) fine-tuned on the city-leaning mix of
# configs/city_stage6.yaml (its header has the data commands), convolutions included, so that the map features
# themselves can learn the specks of noisy maps; a small step size keeps it near stage 5.
#   nnws train --config configs/city_stage6_all.yaml --out runs/city6all
# Not bundled: 10 epochs in 24.1 min (2 threads); network-only city 81.5 % (clean 88.1, noisy 64.6 %), test
# 98.9 %, hard 82.5 % (any of 8 88.0 %) against stage 5's 81.4 (87.2, 66.4), 98.6 and 85.0 (89.0) %.
data:
  train: data/train-city6
  val: data/val-broad
  train_limit: null
  val_limit: 1000
  workers: 2
  cache_dir: data/cache
network:                     # stage 5's network
  depth: 3
  width: 32
  hidden: 512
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
  seed: 33
  epochs: 10
  batch_size: 128
  lr: 5.0e-5
  lr_schedule: cosine
  lr_min: 3.0e-6
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 55
  threads: 2
  init_from: runs/broad5k8/final.pt   # stage 5 (the 0.10.0 bundled weights)
  mirror: 0.5
