# NVIDIA Jetson AGX Orin (64 GB module) in its 15 W nvpmodel power mode: the edge GPU of the
# SpikeClouds paper's Table VII. Published figures with their sources; `estimate: true` marks
# figures not published as such (the note says how they were derived). Nothing here is fitted to
# the paper's Table VII.
name: agx-orin-15w
kind: gpu
description: NVIDIA Jetson AGX Orin 64GB, nvpmodel 15 W mode, dense PyTorch/cuDNN inference on the GPU

sources:
  orin_datasheet: "NVIDIA Jetson AGX Orin Series data sheet (DS-10662-001): 64 GB module, 2048-core Ampere GPU with 64 Tensor Cores, GPU up to 1.3 GHz"
  orin_power_modes: "NVIDIA Jetson Linux Developer Guide, 'Platform Power and Performance', supported nvpmodel modes of Jetson AGX Orin 64GB (15 W mode: 4 CPU cores at 1.11 GHz, GPU max 510 MHz), as reproduced in a public power-mode table"
  orin_forum_power: "NVIDIA developer forum thread 'Maximum power consumption bounds for Orin AGX' (t/323456): GPU-rail power under a GPU stress test, 15 W mode: 5.2 W"
  ampere_whitepaper: "NVIDIA Ampere GA10x architecture whitepaper: one FP32 FMA per CUDA core per clock"
  cuda_launch: "NVIDIA CUDA C++ Best Practices Guide: kernel launches cost microseconds each, which bounds small kernels"

compute:
  time_basis: {value: modelled}
  peak_flops: {value: 2.089e12, estimate: true, source: orin_power_modes, note: "2048 cores (orin_datasheet) x 2 FLOP x 510 MHz (15 W mode GPU cap) = 2.09 TFLOP/s FP32; the clock is taken from a reproduction of NVIDIA's mode table and TPC power gating in the mode is not modelled, so this is an upper bound"}
  efficiency: {value: 0.5, estimate: true, source: ampere_whitepaper, note: "fraction of FP32 peak a cuDNN 3x3 conv reaches; the same choice as for rtx2080, not measured"}
  kernel_overhead_us: {value: 20.0, estimate: true, source: cuda_launch, note: "floor per layer update; twice the rtx2080 choice because the 15 W mode runs the launching CPU cores at 1.1 GHz"}

power:
  dynamic_w: {value: 5.2, estimate: true, source: orin_forum_power, note: "GPU rail under a stress test in the 15 W mode, one user's measurement; the paper's dynamic energy is board power minus idle (jetson-stats), which can differ either way"}
