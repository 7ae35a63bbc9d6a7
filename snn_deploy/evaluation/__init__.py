"""KITTI-style evaluation: rotated BEV / 3D IoU (shapely) and 40-point interpolated AP."""
