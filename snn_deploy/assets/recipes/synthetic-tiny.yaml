# The embedded default checkpoint's recipe: a small SpikeCloudNet that trains on two CPU cores
# on `snn-deploy simulate` data and whose backbone (160 x 160 input, <= 16 channels) runs on
# Lava's CPU backend in seconds. Regenerate snn_deploy/assets/default.pt: see docs/model.md.
name: synthetic-tiny
description: SCNet_16^5 (8-channel first blocks) + f2 neck + center head on simulated MEMS scans, X 0-40 m, Y -20..20 m
encoding:
  grid:
    x_range: [0.0, 40.0]
    y_range: [-20.0, 20.0]
    z_range: [-3.0, 1.0]
    dx: 0.25
    dy: 0.25
  encoding: density
  mode: non_resonant
  dz: 0.25
model:
  architecture: spikecloudnet
  num_blocks: 5
  channels: [8, 8, 16, 16, 16]   # narrow early blocks: they run at 80 x 80 for every scanline
  neck: f2
  neck_channels: 32
  classes: [Car, Pedestrian, Cyclist]
  head:
    channels: 24
    top_k: 60
    score_threshold: 0.05
train:
  epochs: 20
  batch_size: 4
  lr: 0.003
  weight_decay: 0.01
  lambda_reg: 0.0
  augmentation:
    flip_y: true
    rotation: 0.3927
    scaling: [0.95, 1.05]
  seed: 0
