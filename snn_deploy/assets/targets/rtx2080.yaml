# NVIDIA GeForce RTX 2080 (desktop Turing GPU): the GPU the SpikeClouds paper measured latency on
# (Table V, Fig. 3). Published figures, each with its source; `estimate: true` marks figures that
# are not published as such and were chosen here (the note says how). Nothing here is fitted to
# the paper's latencies.
name: rtx2080
kind: gpu
description: NVIDIA GeForce RTX 2080 (reference clocks), dense PyTorch/cuDNN inference

sources:
  nvidia_rtx2080: "NVIDIA, GeForce RTX 2080 specifications (nvidia.com product page): 2944 CUDA cores, 1710 MHz boost clock and 215 W graphics card power (reference card; Founders Edition 1800 MHz, 225 W)"
  turing_whitepaper: "NVIDIA Turing GPU Architecture whitepaper (WP-09183-001, 2018): one FP32 FMA per CUDA core per clock"
  cuda_launch: "NVIDIA CUDA C++ Best Practices Guide: kernel launches cost microseconds each, which bounds small kernels"

compute:
  time_basis: {value: modelled}
  peak_flops: {value: 1.0068e13, source: nvidia_rtx2080, note: "2944 cores x 2 FLOP (FMA) x 1.71 GHz boost = 10.07 TFLOP/s FP32 (turing_whitepaper)"}
  efficiency: {value: 0.5, estimate: true, source: turing_whitepaper, note: "fraction of FP32 peak a cuDNN 3x3 conv reaches on these feature-map sizes; chosen, not measured"}
  kernel_overhead_us: {value: 10.0, estimate: true, source: cuda_launch, note: "floor per layer update (conv + fused BN/neuron kernels, launch and sync); chosen from the guide's microseconds-per-launch order of magnitude"}

power:
  dynamic_w: {value: 215.0, estimate: true, source: nvidia_rtx2080, note: "reference graphics card power; idle power is not subtracted, so this is an upper bound of the dynamic power the paper's method (workload minus idle) would see"}
