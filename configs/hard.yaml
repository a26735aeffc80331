# Stage 1 of the bundled network's recipe: fine-tune the one-hypothesis network (configs/default.yaml)
# into a K = 4 hypothesis network on the
# broadened mix (today's categories + u_turn, side_street, bay_entry, chicane and their tight variants).
#   nnws generate --split train-mix --out data/train-mix     (the generator's mixed splits)
#   nnws generate --split val-mix --out data/val-mix
#   nnws train --config configs/hard.yaml --out runs/hard    (add --resume to continue a stopped run)
#   (stages 2-5 follow: configs/hard_stage2.yaml ... configs/broad_stage5k8.yaml; docs/training.md)
# Budget: ~45 min of steps on the 2-core CPU with 2 threads. Measured (benchmarks/bench_training.py, batch 128,
# load ~1.3-1.6 from other jobs): K = 1 490-590 samples/s, K = 4 370-420, K = 8 270-280; validation with the
# exact judge ~1.1 s per 100 scenarios at K = 4 (more where the best-scored path fails and the others are
# judged). So 45 min at K = 4 see ~0.9-1.1 M samples (~7,000 steps): 8 epochs of up to ~120k scenarios; with a
# larger mix max_minutes stops the run first (best.pt and last.pt are written at the stop; `--resume` with a
# larger max_minutes continues). Loading packs every map's SDF once (~5 ms a map on 2 workers; cached in
# data/cache for --resume), before the max_minutes clock starts.
data:
  train: data/train-mix
  val: data/val-mix
  train_limit: 50000        # the first half of train-mix (prefixes keep the mix): fits the CPU budget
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
  score_weight: 0.1          # score cross entropy against per-hypothesis feasibility
  select_samples: 256        # winner chosen on a 256-sample loss over all K; full loss on the winner
  score_target: loss         # feasible = L_curv + L_coll == 0 (free); "sdf" = feasible_by_sdf (+30 % time)
  score_samples: 256
training:
  seed: 11
  epochs: 10
  batch_size: 128
  lr: 2.5e-4                 # half the from-scratch rate: fine-tuning
  grad_clip: 10.0
  checkpoint_every: 200
  max_minutes: 45
  threads: 2
  init_from: runs/default/best.pt
  init_noise: 0.1            # perturbation of hypotheses 1..K-1 of the copied head (hypothesis 0 exact)
