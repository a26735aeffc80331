# Training recipe of the bundled network nnwarmstart/data/planner_default.pt:
#   nnws train --config configs/default.yaml --out runs/default
#   cp runs/default/best.pt nnwarmstart/data/planner_default.pt
# Paths are relative to the working directory. Sizes and epochs are chosen to fit 90 minutes on the
# 2-core CPU (see the README's training section for the measured time and learning curve).
data:
  train: data/train          # scenario shards (nnws generate --split train)
  val: data/val
  train_limit: null          # null = every training scenario
  val_limit: 1000            # validation scenarios judged each epoch (exact checker)
  workers: 2                 # processes computing the maps' SDFs while loading
  cache_dir: data/cache      # packed arrays (~18 kB per scenario) kept for the next run / --resume
network:
  depth: 3                   # tree depth D: 2**D + 4 = 12 control points
  width: 32                  # channels of the first convolution
  hidden: 256
  use_sdf: false             # occupancy only: no SDF needed at inference
  patch: 4                   # first convolution: 4 x 4 stride 4 (0.8 m cells)
loss:
  gamma: 0.1                 # gated total-curvature weight (paper)
  samples: 1024              # curvature samples M (paper)
  collision_stride: 8        # collision terms at every 8th sample
  discs: 8                   # disc cover of the footprint for the collision terms
  sdf_weight: 1.0
  sdf_margin: 0.05           # [m]
training:
  seed: 0
  epochs: 30
  batch_size: 128            # paper
  lr: 5.0e-4                 # paper (Adam)
  grad_clip: 10.0
  checkpoint_every: 200      # steps between mid-epoch checkpoints
  max_minutes: 88
  threads: 1
