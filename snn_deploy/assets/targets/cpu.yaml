# The host CPU running this tool: time is MEASURED on the machine (dense single-step backbone
# updates, the classical baseline's frames); the compute figures below are only the fallback when
# nothing can be measured. Power is not measurable here (no RAPL in the VM), so it is an estimate
# from the vendor's published TDP.
name: cpu
kind: cpu
description: the machine's CPU cores (2 vCPUs of an AMD EPYC 7001-series host, KVM), PyTorch on CPU

sources:
  this_machine: "lscpu on the machine running the tool: 2 vCPUs, AMD EPYC family 23 model 1 (Zen, 7001 series 'Naples'), ~2.0 GHz (BogoMIPS 3992)"
  amd_epyc_7001: "AMD EPYC 7001 series product specifications (amd.com): 32-core EPYC 7551 / 7601 at 180 W TDP"
  zen_fpu: "AMD Software Optimization Guide for AMD Family 17h processors (pub. 55723): two 128-bit FMA pipes per core = 8 FP32 FMA lanes"

compute:
  time_basis: {value: measured, note: "the energy / run commands time the dense backbone on this machine and label those figures measured"}
  threads: {value: 2, source: this_machine}
  peak_flops: {value: 6.4e10, source: this_machine, note: "2 cores x 2.0 GHz x 16 FP32 FLOP/cycle (zen_fpu); fallback only"}
  efficiency: {value: 0.5, estimate: true, source: zen_fpu, note: "fallback only: fraction of peak a CPU conv reaches; chosen"}
  kernel_overhead_us: {value: 20.0, estimate: true, source: this_machine, note: "fallback only: PyTorch per-op dispatch floor; chosen"}

power:
  dynamic_w: {value: 11.25, estimate: true, source: amd_epyc_7001, note: "2 of 32 cores' share of a 180 W TDP (5.6 W per core); the VM exposes no power counters, so nothing is measured"}
