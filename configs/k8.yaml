# The K = 8 network of the hypotheses ablation (`nnws ablate --studies hypotheses --weights
# runs/k8/best.pt`): the stage-4 K = 4 network (configs/hard_stage4.yaml) grown to 8 hypotheses (each
# stored head copied once, perturbed, its score 3 logits lower; see init_from_checkpoint) and fine-tuned
# briefly on the first 30,000 scenarios of train-hard, so that the copies diverge. Not the bundled network:
# it costs more inference time than K = 4 and was trained for far less time.
#   nnws train --config configs/k8.yaml --out runs/k8
data:
  train: data/train-hard
  val: data/val-mix
  train_limit: 30000         # the first 30,000 of train-hard (stage 4's data)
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
  hypotheses: 8              # K: paths + feasibility scores per inference (one shared trunk)
loss:
  gamma: 0.1
  samples: 1024
  collision_stride: 8
  discs: 8
  sdf_weight: 1.0
  sdf_margin: 0.05
  wta_epsilon: 0.02          # weight of the non-winning hypotheses' mean loss (keeps heads alive)
  score_weight: 0.75         # score cross entropy against per-hypothesis feasibility (as stages 3-4)
  select_samples: 256        # winner chosen on a 256-sample loss over all K; full loss on the winner
  score_target: loss         # feasible = L_curv + L_coll == 0 (free); "sdf" = feasible_by_sdf (+30 % time)
  score_samples: 256
training:
  seed: 15
  epochs: 2
  batch_size: 128
  lr: 1.0e-4                 # stage 4's step size at the start ...
  lr_schedule: cosine        # ... falling along a half cosine ...
  lr_min: 5.0e-6             # ... to this at the last step
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 20
  threads: 2
  init_from: runs/hard4/best.pt  # stage 4's best (the K = 4 network of version 0.9), K = 4 grown to 8
  init_noise: 0.1            # perturbation of the copied heads 4..7
