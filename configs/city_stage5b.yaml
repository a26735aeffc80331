# Candidate stage 5b: the bundled network fine-tuned on 7,122 stored city windows + 8,000 train-hard with the refiner's margins (docs/training.md,
# "Fine-tuning with twelve times the city windows"; not bundled: it loses 3 points on test and 6-8 on hard for
# 1 point on city). The data commands are in that section.
data:
  train: data/stage5b_train
  val: data/city_pool_val
  train_limit: null
  val_limit: 400
  workers: 1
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
  sdf_margin: 0.15
  wta_epsilon: 0.02
  score_weight: 0.75
  select_samples: 256
  score_target: loss
  score_samples: 256
  kappa_margin: 0.03
training:
  seed: 21
  epochs: 12
  batch_size: 128
  lr: 5.0e-05
  lr_schedule: cosine
  grad_clip: 10.0
  checkpoint_every: 50
  max_minutes: 40
  threads: 1
  init_from: runs/hard4/best.pt   # stage 4 (configs/hard_stage4.yaml)
  lr_min: 5.0e-06
  init_noise: 0.0
