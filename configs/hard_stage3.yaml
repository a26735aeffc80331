# Stage 3 of the bundled network's recipe: continue the stage-2 network (the bundled weights of
# stage 2, configs/hard_stage2.yaml) on the whole train-mix split with a cosine-decaying step size and a
# heavier score loss: stage 2's validation accuracy was still rising, and the best-scored hypothesis
# lost 11 points to "any" on val-mix (mis-ranking), so the score gets more weight.
#   nnws generate --split train-mix --out data/train-mix
#   nnws generate --split val-mix --out data/val-mix
#   nnws train --config configs/hard.yaml --out runs/hard          (stage 1)
#   nnws train --config configs/hard_stage2.yaml --out runs/hard2  (stage 2)
#   nnws train --config configs/hard_stage3.yaml --out runs/hard3  (stage 3)
#   (then the next stage; docs/training.md has the whole recipe)
data:
  train: data/train-mix
  val: data/val-mix
  train_limit: null          # all of train-mix
  val_limit: 1000            # judged each epoch by the exact checker (best-scored; the other hypotheses
                             # only where the best-scored one fails, for "any")
  workers: 2
  cache_dir: data/cache
network:                     # must equal the bundled network's architecture except `hypotheses`
  depth: 3
  width: 32
  hidden: 256
  use_sdf: false
  patch: 4
  hypotheses: 4              # K: paths + feasibility scores per inference (one shared trunk)
loss:
  gamma: 0.1
  samples: 1024
  collision_stride: 8
  discs: 8
  sdf_weight: 1.0
  sdf_margin: 0.05
  wta_epsilon: 0.02          # weight of the non-winning hypotheses' mean loss (keeps heads alive)
  score_weight: 0.75         # score cross entropy against per-hypothesis feasibility (stage 2: 0.5)
  select_samples: 256        # winner chosen on a 256-sample loss over all K; full loss on the winner
  score_target: loss         # feasible = L_curv + L_coll == 0 (free); "sdf" = feasible_by_sdf (+30 % time)
  score_samples: 256
training:
  seed: 13
  epochs: 10
  batch_size: 128
  lr: 1.5e-4                 # stage 2's step size at the start ...
  lr_schedule: cosine        # ... falling along a half cosine ...
  lr_min: 1.0e-5             # ... to this at the last step
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 60
  threads: 2
  init_from: runs/hard2/best.pt  # stage 2's best (= the stage-2 bundled weights; same K: every weight copied)
  init_noise: 0.0            # the heads already differ: copy them exactly
