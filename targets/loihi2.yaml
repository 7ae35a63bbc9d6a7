# Intel Loihi 2 (one chip; Oheo Gulch board = 1 chip, Kapoho Point = 8 chips).
# Every figure carries its source (a key of `sources`); `estimate: true` marks figures that are not
# published for Loihi 2 and were derived here (the note says how). The compiler and the cost model
# read limits and costs from this file only.
name: loihi2
kind: neuromorphic
description: Intel Loihi 2 neuromorphic research chip, simulated by Lava's CPU backend (fixed_pt)

sources:
  loihi2_brief: "Intel Labs, 'Taking Neuromorphic Computing to the Next Level with Loihi 2', technology brief, 2021"
  davies2018: "M. Davies et al., 'Loihi: A Neuromorphic Manycore Processor with On-Chip Learning', IEEE Micro 38(1), 2018, Table 2"
  lava_dl_yolo_kp: "lava-dl tutorial 'YOLO-KP on Loihi 2', its Loihi 2 profiling script (per-op times, barrier, PIO link rates, usable cores)"
  lava_dl_pilotnet: "lava-dl tutorial 'PilotNet LIF on Loihi 2' (74 cores, ~342 frames/s at 16 steps/frame)"
  lava_fixed_pt: "lava-nc 0.10.0 source, lava/proc/lif/models.py and lava/proc/conv/models.py (fixed_pt precisions)"
  shrestha2023: "S. B. Shrestha et al., 'Efficient Video and Audio Processing with Loihi 2', ICASSP 2024 (arXiv 2310.03251)"

chip:
  neuro_cores: {value: 128, source: loihi2_brief}
  usable_neuro_cores: {value: 120, source: lava_dl_yolo_kp, note: "cores counted as usable by Intel's profiling scripts"}
  mesh: {value: [8, 16], source: loihi2_brief, note: "8 x 16 mesh of neuro cores"}
  max_neurons: {value: 1048576, source: loihi2_brief, note: "up to 1M neurons per chip"}
  max_synapses: {value: 120000000, source: loihi2_brief, note: "up to 120M synapses per chip"}
  embedded_cpus: {value: 6, source: loihi2_brief, note: "embedded x86 cores for I/O and management"}
  max_chips: {value: 8, source: loihi2_brief, note: "Kapoho Point board"}

core:
  max_neurons: {value: 8192, source: loihi2_brief, note: "1M neurons / 128 cores"}
  memory_bytes: {value: 131072, source: loihi2_brief, note: "128 KB flexibly partitioned synaptic + state memory"}
  neuron_state_bytes: {value: 6, estimate: true, source: lava_fixed_pt, note: "u and v at 24 bits each"}
  max_fan_in_axons: {value: 4096, estimate: true, source: loihi2_brief, note: "input axon routing table entries per core; not published as a single figure, taken as half the neuron count"}
  max_fan_out_axons: {value: 4096, estimate: true, source: loihi2_brief, note: "output axon entries per core; as for fan-in"}
  axon_in_bytes: {value: 4, estimate: true, source: loihi2_brief, note: "one 32-bit input-axon routing entry per input neuron a core listens to; not published, an estimate"}
  axon_out_bytes: {value: 4, estimate: true, source: loihi2_brief, note: "one 32-bit output-axon entry per neuron (at least one destination core); not published, an estimate"}
  conv_weight_sharing: {value: true, source: loihi2_brief, note: "Loihi 2 compresses convolutional connectivity: a core stores its kernel slice once, not once per neuron"}

bits:
  weight: {value: 8, source: loihi2_brief, note: "up to 8-bit weights with a per-layer exponent"}
  weight_exp_min: {value: -8, source: lava_fixed_pt}
  weight_exp_max: {value: 7, source: lava_fixed_pt}
  u: {value: 24, source: lava_fixed_pt}
  v: {value: 24, source: lava_fixed_pt}
  decay: {value: 12, source: lava_fixed_pt, note: "du, dv in units of 1/4096"}
  vth: {value: 17, source: lava_fixed_pt, note: "vth mantissa, compared as vth << 6"}
  bias_mant: {value: 13, source: lava_fixed_pt, note: "signed"}
  bias_exp: {value: 3, source: lava_fixed_pt}
  max_message_bits: {value: 24, source: lava_fixed_pt, note: "graded spike payload"}

cost:
  # Loihi 2 time per operation, as used by Intel's own public profiling scripts.
  time_synop_ns: {value: 0.66, source: lava_dl_yolo_kp}
  time_neuron_update_ns: {value: 4.0, source: lava_dl_yolo_kp}
  time_barrier_us: {value: 10.0, source: lava_dl_yolo_kp, note: "minimum barrier synchronisation per time step"}
  # Energy per operation: Loihi 1 figures (Davies 2018, Table 2). Loihi 2 per-op energies are not
  # published; these are used unscaled and marked as estimates (Loihi 2 is a newer process node, so
  # they are an upper bound rather than a fit).
  energy_synop_pj: {value: 23.6, estimate: true, source: davies2018, note: "Loihi 1 synaptic spike op, used unscaled for Loihi 2"}
  energy_neuron_update_pj: {value: 52.0, estimate: true, source: davies2018, note: "Loihi 1 neuron update when inactive (52 pJ; 81 pJ when active), used unscaled for every update: a lower bound on neuron energy"}
  energy_spike_in_tile_pj: {value: 1.7, estimate: true, source: davies2018, note: "Loihi 1 within-tile spike energy, used unscaled"}
  energy_tile_hop_pj: {value: 3.5, estimate: true, source: davies2018, note: "Loihi 1 3-4 pJ per tile hop (mid value), used unscaled"}
  time_tile_hop_ns: {value: 4.1, estimate: true, source: davies2018, note: "Loihi 1 per-hop latency"}
  chip_link_graded_spikes_per_s: {value: 67000000, source: lava_dl_yolo_kp, note: "PIO link, 12-byte graded spikes"}
  chip_link_binary_spikes_per_s: {value: 100000000, source: lava_dl_yolo_kp}

anchors:
  # Public measurements the partitioner and the time model are checked against (never fitted to).
  pilotnet_cores: {value: 74, source: lava_dl_pilotnet}
  pilotnet_frames_per_s: {value: 342, source: lava_dl_pilotnet, note: "16 time steps per frame"}
