"""Point clouds in and out: the KITTI object layout (real or simulated) and the MEMS simulator.

Public entry points: ``kitti.KittiDataset``, ``kitti.read_velodyne``, ``kitti.read_sensor_meta``,
``labels.Object3D``, ``calib.Calib``, ``simulator.simulate_dataset``.
"""
