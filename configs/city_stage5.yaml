# Candidate stage 5: fine-tune the bundled network (stage 4, configs/hard_stage4.yaml) on the broader mix
# train-city-hard (half city street windows through the conservative window with resolution, rotation,
# clutter-density and sensor-noise randomization; half train-hard), at a low step size so the families it
# knows are kept. The first 1,200 of train-city-hard (seed 10010) fit the CPU time of one session.
#   nnws generate --mix train-city-hard --seed 10010 --n 1200 --shard-size 200 --workers 1 --out data/train-city-hard-2k
#   nnws generate --mix train-city-hard --seed 10011 --n 200 --workers 1 --out data/val-city-hard
#   nnws train --config configs/city_stage5.yaml --out runs/city5
# Not bundled: on the same problems it is no better on city than the bundled weights (network-only,
# first 300 of the city split: 71.3 % against 71.7 %), and it loses on test (94.7 % against 95.8 %) and
# hard (69.0 % against 72.7 %; any of 4: 86.3 % against 87.7 %); docs/training.md, "Fine-tuning on city street problems". All 12
# epochs ran in 6.4 min on 1 thread; validation accuracy peaked at epoch 3 (76.5 %) while the validation
# loss rose from epoch 2, so 1,200 scenarios are too few: the step size 1e-4 (seed 16) did no better.
data:
  train: data/train-city-hard-2k
  val: data/val-city-hard
  train_limit: null
  val_limit: 200
  workers: 1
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
  seed: 15
  epochs: 12
  batch_size: 128
  lr: 3.0e-5
  lr_schedule: cosine
  lr_min: 3.0e-6
  grad_clip: 10.0
  checkpoint_every: 5
  max_minutes: 11
  threads: 1
  init_from: runs/hard4/best.pt   # stage 4 (configs/hard_stage4.yaml)
  init_noise: 0.0
