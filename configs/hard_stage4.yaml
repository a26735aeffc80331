# Stage 4 of the bundled network's recipe: continue the stage-3 network (configs/hard_stage3.yaml)
# on fresh data that weights the tight variants higher (train-hard: 40 % original categories, 18.3 %
# families, 41.7 % tight variants; nnwarmstart/scenarios/mixes.py). On the hard split the stage-3 network
# found a feasible hypothesis for 84 % of the problems, but for only 40-83 % of each tight variant, which
# make up half of that split and a quarter of train-mix.
#   nnws generate --split train-hard --out data/train-hard    (100,000 scenarios, seed 7007)
#   nnws generate --split val-mix --out data/val-mix
#   nnws train --config configs/hard_stage3.yaml --out runs/hard3  (stage 3; see its header for 1-2)
#   nnws train --config configs/hard_stage4.yaml --out runs/hard4
#   (then the next stage; docs/training.md has the whole recipe)
data:
  train: data/train-hard
  val: data/val-mix          # the same validation set as stages 1-3, so the curves continue
  train_limit: null          # all of train-hard
  val_limit: 1000            # judged each epoch by the exact checker (best-scored; the other hypotheses
                             # only where the best-scored one fails, for "any")
  workers: 2
  cache_dir: data/cache
network:                     # the bundled network's architecture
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
  seed: 14
  epochs: 10
  batch_size: 128
  lr: 1.0e-4                 # below stage 3's start: new data, same network
  lr_schedule: cosine
  lr_min: 5.0e-6
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 75
  threads: 2
  init_from: runs/hard3/best.pt  # stage 3's best (= the stage-3 bundled weights; every weight copied)
  init_noise: 0.0
