# Candidate stage 5 of the bundled network's recipe, anchored: configs/broad_stage5w.yaml (the stage-4
# network widened to hidden 512, the broader mix of configs/broad_stage5.yaml, half of every batch mirrored)
# plus a term that keeps the hypotheses near the stage-4 network's on the unmirrored scenes of the
# categories it was trained on (training.anchor; the city windows and random_path worlds are left free), so
# that learning the street scenes does not cost the maneuvers at the limits their hypotheses.
#   nnws train --config configs/broad_stage5a.yaml --out runs/broad5a
data:
  train: data/train-broad
  val: data/val-broad
  train_limit: null
  val_limit: 1000
  workers: 2
  cache_dir: data/cache
network:                     # the bundled network with a twice as wide head (K = 4; inference 1.18x on one CPU thread)
  depth: 3
  width: 32
  hidden: 512                # twice the bundled head: the bundled network widened (same paths at the start)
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
  seed: 23
  epochs: 25
  batch_size: 128
  lr: 1.0e-4
  lr_schedule: cosine
  lr_min: 3.0e-6
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 55
  threads: 2
  init_from: runs/hard4/best.pt   # stage 4 (configs/hard_stage4.yaml)
  init_noise: 0.0
  mirror: 0.5                # half of each batch mirrored across the car's axis
  anchor: 100.0              # keep the stage-4 network's hypotheses (tree outputs) on the scenes it was trained on
  anchor_skip: [city, city_noisy, random_path]   # ... and leave the new kinds of scenes free
