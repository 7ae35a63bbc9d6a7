# SpikeCloudNet on JRDB22 (pedestrians only), paper Sec. IV-B2: X, Y -40..40 m, Z -2..2 m,
# 50 epochs. JRDB is converted to the KITTI layout (label class Pedestrian) before training.
name: jrdb
description: SpikeCloudNet for pedestrians, JRDB22 range X/Y -40..40 m, Z -2..2 m
encoding:
  grid:
    x_range: [-40.0, 40.0]
    y_range: [-40.0, 40.0]
    z_range: [-2.0, 2.0]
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
  classes: [Pedestrian]
  head:
    channels: 64
train:
  epochs: 50
  batch_size: 4
  lr: 0.003
  weight_decay: 0.01
  lambda_reg: 0.0
  augmentation:
    flip_y: true
    rotation: 0.785398
    scaling: [0.95, 1.05]
  seed: 0
