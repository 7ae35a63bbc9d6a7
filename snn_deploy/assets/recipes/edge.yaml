# Reduced-range edge configuration of the paper's latency/energy study (Table VII):
# X 0-10 m, Y -5..5 m, the KITTI encoding otherwise. A 134 x 134 BEV grid keeps the
# backbone within a few Loihi 2 chips' cores.
name: edge
description: SpikeCloudNet, reduced range X 0-10 m, Y -5..5 m (paper Table VII)
encoding:
  grid:
    x_range: [0.0, 10.0]
    y_range: [-5.0, 5.0]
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
train:
  epochs: 100
  batch_size: 4
  lr: 0.003
  weight_decay: 0.01
  lambda_reg: 0.5       # Table IV: sparsity 0.98 at a small mAP cost, the edge trade-off
  augmentation:
    flip_y: true
    rotation: 0.785398
    scaling: [0.95, 1.05]
  seed: 0
