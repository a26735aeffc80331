# Stage 2 of the bundled network's recipe: continue the K = 4 network of stage 1
# (configs/hard.yaml) on the whole train-mix split (100,000 scenarios) with a stronger score loss, so
# that the best-scored hypothesis is the feasible one more often.
#   nnws generate --split train-mix --out data/train-mix       (all 100,000; stage 1 read the first 50,000)
#   nnws train --config configs/hard.yaml --out runs/hard      (stage 1)
#   nnws train --config configs/hard_stage2.yaml --out runs/hard2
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
  score_weight: 0.5          # score cross entropy against per-hypothesis feasibility
  select_samples: 256        # winner chosen on a 256-sample loss over all K; full loss on the winner
  score_target: loss         # feasible = L_curv + L_coll == 0 (free); "sdf" = feasible_by_sdf (+30 % time)
  score_samples: 256
training:
  seed: 12
  epochs: 6
  batch_size: 128
  lr: 1.5e-4                 # lower again: a second fine-tuning stage
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 32
  threads: 2
  init_from: runs/hard/best.pt   # stage 1's best (same K: every weight copied)
  init_noise: 0.1            # perturbation of hypotheses 1..K-1 of the copied head (hypothesis 0 exact)
