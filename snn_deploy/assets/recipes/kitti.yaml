# SpikeCloudNet on KITTI, the paper's configuration (SpikeClouds Sec. IV-A/B, Table V):
# density encoding, non-resonant scanlines of dz = 0.20 m, 0.075 m BEV grid,
# SCNet_128^5, two-scale neck (f2), center head, AdamW, 100 epochs.
name: kitti
description: SpikeCloudNet, KITTI range X 0-70.4 m, Y -40..40 m, Z -3..1 m (paper Table V)
encoding:
  grid:
    x_range: [0.0, 70.4]
    y_range: [-40.0, 40.0]
    z_range: [-3.0, 1.0]
    dx: 0.075
    dy: 0.075
  encoding: density
  mode: non_resonant
  dz: 0.2
model:
  architecture: spikecloudnet
  num_blocks: 5
  channels: 128
  neck: f2
  neck_channels: 128
  classes: [Car, Pedestrian, Cyclist]
  head:
    channels: 64
    top_k: 100
    score_threshold: 0.1
train:
  epochs: 100
  batch_size: 4
  lr: 0.003
  weight_decay: 0.01
  lambda_reg: 0.0       # Table IV: 0 gives the best mAP; 0.5-5 trade accuracy for sparsity
  augmentation:
    flip_y: true
    rotation: 0.785398  # +-45 deg
    scaling: [0.95, 1.05]
  seed: 0
