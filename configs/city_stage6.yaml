# Stage 6 of the bundled network's recipe: stage 5 (configs/broad_stage5k8.yaml) trained on, on a mix that
# leans to city streets with sensor noise. Stage 4's units stay held (training.freeze_from); the units and
# hypotheses stage 5 added keep learning. Noisy city maps were stage 5's weak spot (66 % network-only against
# 87 % on clean ones, the car over single specks), and noisy windows cost nothing to make from clean ones:
# window noise (speckle the size the conservative window makes of it, unknown patches) drawn off each
# reference path's footprint, so every reference stays feasible.
#   nnws generate --merge data/train-city-a data/train-city-b data/train-city-c --noise-seed 12012 \
#       --out data/train-city-noised                                  (23,000 noisy copies, about 2 min)
#   nnws generate --merge data/train-city-a data/train-city-b data/train-city-c data/train-city-noised \
#       data/train-hard-50k data/random-path-12k --ranges all all all all 0:25000 0:6000 --out data/train-city6
#   nnws train --config configs/city_stage6.yaml --out runs/city6
# (the data sets are those of configs/broad_stage5.yaml's header; 77,000 scenarios: 60 % city, 30 % of
# them noisy as drawn and all 23,000 noised copies, 32 % train-hard, 8 % random_path)
# Not bundled: stopped after 6 of 14 epochs (18.5 min, 2 threads); after epoch 4 city 81.3 % network-only (noisy 65.0 %)
# against stage 5's 81.4 % (66.4 %): with the convolutions fixed the added units do not learn the specks.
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
  seed: 31
  epochs: 14
  batch_size: 128
  lr: 1.0e-4
  lr_schedule: cosine
  lr_min: 3.0e-6
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 50
  threads: 2
  init_from: runs/broad5k8/final.pt   # stage 5 (the 0.10.0 bundled weights)
  freeze_init: true
  freeze_from: runs/hard4/best.pt     # stage 4's units stay as they were
  mirror: 0.5
