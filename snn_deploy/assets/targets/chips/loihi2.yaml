# One Intel Loihi 2 chip: the description every Loihi 2 board (oheo-gulch, kapoho-point,
# hala-point, loihi2) takes as its `base`. Every figure carries its source (a key of `sources`);
# `estimate: true` marks figures not published for Loihi 2 (the note says how they were derived);
# "calibration" figures were derived from Intel's own measurements of lava-dl's PilotNet-LIF on the
# chip (compiler log, time, power; see the `anchors` section), each note says how. The compiler
# and the cost model read limits and costs from the board files only.
kind: neuromorphic
description: Intel Loihi 2 neuromorphic research chip

sources:
  loihi2_brief: "Intel Labs, 'Taking Neuromorphic Computing to the Next Level with Loihi 2', technology brief, 2021"
  davies2018: "M. Davies et al., 'Loihi: A Neuromorphic Manycore Processor with On-Chip Learning', IEEE Micro 38(1), 2018, Table 2"
  lava_dl_yolo_kp: "lava-dl tutorial 'YOLO-KP on Loihi 2', its Loihi 2 profiling script (per-op times, barrier, PIO link rates, usable cores) and its compiler log (up to 3584 neurons per core)"
  intel_pilotnet_log: "lava-dl tutorials/lava/lib/dl/netx/pilotnet_snn/benchmark.ipynb (commit b9e3691): Intel's compiler log for PilotNet-LIF on one Loihi 2 chip, per-core registers AxonIn, NeuronGr, Neurons, Synapses, AxonMap, AxonMem and the SynMem register limit (12000)"
  intel_pilotnet_run: "the same notebook's measurement on an Oheo Gulch board: 408.91 frames/s at 16 steps per frame (152.9 us per step), 0.679 W = 0.447 W dynamic + 0.232 W static, 1.094 mJ dynamic per frame"
  lava_fixed_pt: "lava-nc 0.10.0 source, lava/proc/lif/models.py and lava/proc/conv/models.py (fixed_pt precisions)"
  timcheck2026: "J. Timcheck, A. Pierro, S. B. Shrestha, 'Loihi 2 runtime model', arXiv 2601.10035 (2026): runtime per step = max(dendrite ops, synaptic ops, synaptic-memory reads, link bits / bandwidth, barrier)"
  validate_loihi2: "scripts/validate_loihi2.py of this project: prices lava-dl's PilotNet-LIF file (image.npy as the input layer's bias, 16 steps) with every other figure of this file and prints the ratio to the measurement"

chip:
  neuro_cores: {value: 128, source: loihi2_brief}
  usable_neuro_cores: {value: 120, source: lava_dl_yolo_kp, note: "cores counted as usable by Intel's profiling scripts"}
  mesh: {value: [8, 16], source: loihi2_brief, note: "8 x 16 mesh of neuro cores"}
  max_neurons: {value: 1048576, source: loihi2_brief, note: "up to 1M neurons per chip"}
  max_synapses: {value: 120000000, source: loihi2_brief, note: "up to 120M synapses per chip"}
  embedded_cpus: {value: 6, source: loihi2_brief, note: "embedded x86 cores for I/O and management"}

core:
  # The registers of Intel's compiler log, per core. A core holds one tile of one layer (one
  # neuron group).
  max_neurons: {value: 3584, source: lava_dl_yolo_kp, note: "calibration: the most neurons Intel's compiler puts on a core (YOLO-KP, 87.5 % of 4096); in PilotNet-LIF it splits a 4096-neuron tile (conv 22x4x64) and keeps 3168. The brief's 8192 is the memory's ceiling for the simplest neurons, not what the compiler places"}
  synmem_words: {value: 12000, source: intel_pilotnet_log, note: "SynMem register limit in the compiler's violation message"}
  synmem_word_bits: {value: 64, estimate: true, source: intel_pilotnet_log, note: "calibration: a word of 64 bits holding 8 conv weights of 8 bits explains the 81 words of the 3x3x3 -> 24 conv tile; 4 dense synapses of 16 bits per word explain the 10, 150 and 1300 words of the dense 10-, 50- and 100-input layers"}
  dense_synapse_bits: {value: 16, estimate: true, source: intel_pilotnet_log, note: "calibration (see synmem_word_bits): a dense synapse is an 8-bit weight with its 8-bit neuron index"}
  max_axon_in: {value: 4096, estimate: true, source: intel_pilotnet_log, note: "input-axon entries per core; the log shows 2560 in use (dense 2560 inputs), the limit is not printed: taken as 4096"}
  max_axon_map: {value: 4096, estimate: true, source: intel_pilotnet_log, note: "output-axon map entries per core; the log shows up to 1280 in use; limit not printed, taken as 4096"}
  max_axon_mem: {value: 4096, estimate: true, source: intel_pilotnet_log, note: "output-axon memory words per core; the log shows up to 731 in use; limit not printed, taken as 4096"}
  tile_x_power_of_two: {value: true, source: intel_pilotnet_log, note: "calibration: every conv and input tile of the log is cut along x in a power of two (16, 4, 4, 8, 8, 16 columns), keeping y and f whole"}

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
  # Time per step and core = max(neuron updates, synaptic ops, synaptic-memory words read, spikes
  # sent) x their times; step = slowest core + barrier, or the busiest chip link if slower.
  time_synop_ns: {value: 0.66, source: lava_dl_yolo_kp}
  time_neuron_update_ns: {value: 4.0, source: lava_dl_yolo_kp}
  time_spike_ns: {value: 0.21, estimate: true, source: davies2018, note: "Loihi 1's 2.1 ns per spike sent within a tile, over the brief's ~10x faster spike generation"}
  time_synmem_word_ns: {value: 8.21, source: validate_loihi2, note: "calibration, the one fitted time figure: the read time per synaptic-memory word that makes the modelled PilotNet-LIF step equal the measured 152.9 us (intel_pilotnet_run); it carries whatever per-event work the other rates miss"}
  time_barrier_us: {value: 10.0, source: lava_dl_yolo_kp, note: "barrier synchronisation per time step"}
  time_tile_hop_ns: {value: 4.1, estimate: true, source: davies2018, note: "Loihi 1 per-hop latency; pipelined behind the cores' work, not in the step time"}
  chip_link_graded_spikes_per_s: {value: 67000000, source: lava_dl_yolo_kp, note: "PIO link, 12-byte graded spikes"}
  chip_link_binary_spikes_per_s: {value: 100000000, source: lava_dl_yolo_kp}
  # Energy per operation: Loihi 1 figures (Davies 2018, Table 2); none is published for Loihi 2.
  # Their sum over a run's counted operations is scaled by energy_calibration.
  energy_synop_pj: {value: 23.6, estimate: true, source: davies2018, note: "Loihi 1 synaptic spike op"}
  energy_neuron_update_pj: {value: 52.0, estimate: true, source: davies2018, note: "Loihi 1 neuron update (inactive 52 pJ; active 81 pJ), for every update"}
  energy_spike_in_tile_pj: {value: 1.7, estimate: true, source: davies2018, note: "Loihi 1 within-tile spike energy"}
  energy_tile_hop_pj: {value: 3.5, estimate: true, source: davies2018, note: "Loihi 1 3-4 pJ per tile hop (mid value)"}
  energy_calibration: {value: 0.839, source: validate_loihi2, note: "calibration, the one fitted energy factor: measured 1.094 mJ dynamic per PilotNet-LIF frame (intel_pilotnet_run) over the Loihi 1 per-op sum of that run"}

power:
  static_w_per_chip: {value: 0.232, source: intel_pilotnet_run, note: "static (leakage) power of one chip measured under PilotNet-LIF; earlier runs of the notebook split static/dynamic up to 1.8x differently"}

anchors:
  # The measurements the calibration figures above were derived from (and are checked against).
  pilotnet_lif_cores: {value: 74, source: intel_pilotnet_log}
  pilotnet_lif_step_us: {value: 152.9, source: intel_pilotnet_run}
  pilotnet_lif_e_dyn_mj: {value: 1.094, source: intel_pilotnet_run}
  pilotnet_sdnn_cores: {value: 61, source: intel_pilotnet_log, note: "PilotNet-SDNN notebook (the same stack, input through an adapter)"}
