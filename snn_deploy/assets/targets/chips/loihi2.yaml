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
  intel_yolo_kp_tables: "lava-dl tutorials/lava/lib/dl/netx/yolo_kp/run.ipynb (commit d825ac5): Intel's compiler utilisation per register in percent of capacity for YOLO-KP (574 cores, input through an adapter), and a profiling run of the same network with the input layer on cores, absolute register counts per core (1022 cores); as quoted in ../shared/anchors/loihi2-measured.md"
  intel_pilotnet_runs: "lava-dl tutorials/lava/lib/dl/netx/pilotnet_snn/benchmark.ipynb as committed six times (b9e3691, baa23ad, b5200e2, 76c8fbb on an Oheo Gulch board; d24200a, f49e18b on a Kapoho Point build): the same network and input, 16 steps per frame, 10000 steps; frames/s, dynamic and static power per run (as quoted in ../shared/anchors/loihi2-measured.md, 'every public run')"
  intel_profiler: "lava-dl's Loihi 2 profiling (lava.utils.loihi2_profiler) counters and plots in the PilotNet-LIF, PilotNet-SDNN and YOLO-KP notebooks: neuron updates (dendrite_updates) counted for every allocated compartment of a core at every step, padding included; ucode_passes = 2 for sdn_relu in the YOLO-KP script; PilotNet-SDNN's counters = 2 x allocated x steps, PilotNet-LIF's about 2 x allocated x steps + one per output spike (as quoted in ../shared/anchors/loihi2-measured.md, 'What Intel's profiler counts')"
  loihi2_ports: "Intel Labs, Loihi 2 technology brief (2021) and its chip diagram: six parallel-IO (PIO) chip-to-chip ports around the core mesh, for 3D multi-chip scaling"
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
  # neuron group). Calibrated on both anchors (../shared/anchors/loihi2-measured.md): PilotNet-LIF's
  # and -SDNN's logs (intel_pilotnet_log) and YOLO-KP's two tables (intel_yolo_kp_tables).
  max_neurons: {value: 3584, source: intel_yolo_kp_tables, note: "calibration: the most neurons Intel's compiler puts on a core in either anchor (YOLO-KP, 87.5 % of the 4096 Neurons capacity that the percent table implies); PilotNet-LIF splits a 4096-neuron tile (conv 22x4x64) and keeps 2048"}
  tile_address_space: {value: 4096, source: intel_yolo_kp_tables, note: "calibration: every conv and dense tile of both anchors (16 rows) has x, y and f each rounded up to a power of two multiplying to at most 4096 (e.g. (8, 28, 16) -> 8 x 32 x 16, (4, 15, 36) -> 4 x 16 x 64): the neurons of a tile are addressed in a power-of-two box of the 4096-neuron capacity. Input layers (PilotNet's (16, 66, 3)) are not held to it"}
  synmem_words: {value: 12000, source: intel_pilotnet_log, note: "the SynMem limit printed in PilotNet-LIF's violation message, for its 2560-input dense layer (core 3 counting from the output; allocation 61440, max_ratio 6); applied to dense layers: only under it does that layer need Intel's 12 cores (17 neurons per core need 12800 words). No conv row of either anchor exceeds it except YOLO-KP's, which follow conv_synapse_words"}
  conv_synapse_words: {value: 16000, source: intel_yolo_kp_tables, note: "capacity of the Synapses register in YOLO-KP's percent table (13824 words = 86.4 %, 12672 = 79.2 %); applied to conv layers, whose kernel slice is stored once per core: YOLO-KP's layers 5, 7 and 9 use 12672 to 13824 words per core, over the 12000 of PilotNet's message"}
  synmem_word_bits: {value: 64, estimate: true, source: intel_yolo_kp_tables, note: "calibration: a 64-bit word; with the weights' own precision (lava-dl netx's optimize_weight_bits) a conv row of tf output channels takes ceil(tf x bits / 64) words, which gives YOLO-KP's 54, 576, 1728, 11520, 13824, 13824 and 3072 words exactly (layers 1, 2, 3, 6, 7, 9, 10 of the YOLO-KP-like file)"}
  dense_synapse_bits: {value: 16, estimate: true, source: intel_pilotnet_log, note: "calibration: a dense synapse is stored as an 8-bit weight slot with an 8-bit neuron index whatever the weights' precision: PilotNet-LIF's and -SDNN's dense rows print the same words (7253, 1300, 150, 10) though their weights need 3, 4, 5, 6 and 4, 6, 5, 4 bits; 4 synapses a word give the 10-, 50- and 100-input rows exactly and 7680 words (9 neurons) for the 2560-input one"}
  input_encoder_units: {value: 13, source: intel_yolo_kp_tables, note: "neuron units of one sigma-delta encoder of an input layer on cores: YOLO-KP's input row prints Neurons 17472 for a (16, 28, 3) tile of 1344 encoders"}
  max_input_encoders: {value: 1344, source: intel_yolo_kp_tables, note: "calibration: the encoders per core of YOLO-KP's input row (448x448x3 on 448 cores), the one input layer on cores measured with sigma-delta encoders; a CUBA input layer (PilotNet-LIF's) is held to max_neurons instead"}
  max_axon_in: {value: 4096, estimate: true, source: intel_pilotnet_log, note: "input-axon entries per core; the log shows 2560 in use (dense 2560 inputs), the limit is not printed: taken as 4096"}
  max_axon_map: {value: 4096, estimate: true, source: intel_pilotnet_log, note: "output-axon map entries per core; the logs show up to 2688 in use; limit not printed, taken as 4096"}
  max_axon_mem: {value: 4096, estimate: true, source: intel_pilotnet_log, note: "output-axon memory words per core; the logs show up to 731 in use; limit not printed, taken as 4096"}
  # How the chip counts neuron updates (intel_profiler): allocated compartments (a core's tile,
  # padding included) x microcode passes x steps, plus the updates an output spike adds.
  neuron_passes_sigma_delta: {value: 2, source: intel_profiler, note: "ucode_passes = 2 for sdn_relu (Intel's YOLO-KP script); PilotNet-SDNN's counters are 2 x allocated x steps on every core within about 1 %"}
  neuron_passes_cuba: {value: 2, source: intel_profiler, note: "PilotNet-LIF's counters: about 2 x allocated compartments x steps (plus one per output spike); no script states it for CUBA neurons"}
  neuron_updates_per_spike_cuba: {value: 1, source: intel_profiler, note: "PilotNet-LIF's counters: one more update per output spike (the reset)"}
  neuron_updates_per_spike_sigma_delta: {value: 0, source: intel_profiler, note: "PilotNet-SDNN's counters show none beyond 2 x allocated x steps"}
  tile_x_power_of_two: {value: true, source: intel_pilotnet_log, note: "calibration: every conv and input tile of both anchors is cut along x in a power of two no wider than the layer (PilotNet 16, 4, 4, 8, 8, 16; YOLO-KP 8, 8, 4, 4, 4, 8, 8, 2, 8, 4, 16 columns)"}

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
  # sent) x their times; step = slowest core + barrier, or the busiest link if slower: every
  # directed chip-to-chip link with every message routed over it (board.routing), or the
  # messages entering the board over its input link (an adapter's, or a first layer's inputs). What is calibrated on what:
  # time_synmem_word_ns and energy_calibration (and power.static_w_per_chip) on every public run
  # of PilotNet-LIF's benchmark, each with the range of those runs (anchors.pilotnet_lif_run_*);
  # nothing here on YOLO-KP (no time or energy of it is published), whose tables calibrate the
  # core section's registers. A delta encoder on cores is updated as
  # core.input_encoder_units neurons (time and energy).
  time_synop_ns: {value: 0.66, source: lava_dl_yolo_kp}
  time_neuron_update_ns: {value: 4.0, source: lava_dl_yolo_kp}
  time_spike_ns: {value: 0.21, estimate: true, source: davies2018, note: "Loihi 1's 2.1 ns per spike sent within a tile, over the brief's ~10x faster spike generation"}
  time_synmem_word_ns: {value: 15.69, range: [15.632, 15.912], source: validate_loihi2, note: "calibration, the one fitted time figure: the read time per synaptic-memory word that makes the modelled PilotNet-LIF step equal each measured one (the four Oheo Gulch runs of intel_pilotnet_runs, 150.4-152.9 us; scripts/validate_loihi2.py --calibrate): value their median, range their spread. The Kapoho Point build's two runs (182 us) do not enter: a different board and software build, 20 % slower on the same one-chip workload, a cost no per-operation figure of the chip carries. It carries whatever per-event work the other rates miss"}
  time_barrier_us: {value: 10.0, source: lava_dl_yolo_kp, note: "barrier synchronisation per time step"}
  time_tile_hop_ns: {value: 4.1, estimate: true, source: davies2018, note: "Loihi 1 per-hop latency; pipelined behind the cores' work, not in the step time (mesh time: hops are counted and priced in energy, the mesh links' own bandwidth is not modelled: Timcheck et al.'s mesh-link term needs a message size in bits, which is not published)"}
  # Messages that cross chips: one per (spike, destination core on another chip), graded or
  # binary by the sending layer's neurons (sigma-delta neurons send graded spikes), each over the
  # route between the two chips (board.routing), every directed link they cross loaded with it.
  # Per destination core rather than per destination chip: Loihi's mesh routes a spike as one
  # message per destination core (davies2018: a neuron's fan-out to k cores is k spike
  # messages; no multicast is published for Loihi 2); the JSON gives the per-chip rule beside it.
  # The link's rate is Intel's derivation in its YOLO-KP profiling script: a PIO link of 8 bits
  # x 800 MHz carries 800 MB/s; a remote graded spike is 3 x 4 bytes (remote header, spike
  # header, payload), 67 M/s; a binary one 100 M/s (8 bytes: the two headers).
  chip_link_bytes_per_s: {value: 800000000, source: lava_dl_yolo_kp, note: "PIO link, 8 bits x 800 MHz; every directed chip-to-chip link, and the link an input adapter's messages enter the board by (estimate: the host link's own rate is not published)"}
  graded_spike_bytes: {value: 12, source: lava_dl_yolo_kp, note: "remote header, spike header and payload, 4 bytes each: 67 M graded spikes/s"}
  binary_spike_bytes: {value: 8, source: lava_dl_yolo_kp, note: "derived: 800 MB/s over the script's 100 M binary spikes/s (the two headers, no payload)"}
  # Energy per operation: Loihi 1 figures (Davies 2018, Table 2); none is published for Loihi 2.
  # Their sum over a run's counted operations is scaled by energy_calibration.
  energy_synop_pj: {value: 23.6, estimate: true, source: davies2018, note: "Loihi 1 synaptic spike op"}
  energy_neuron_update_pj: {value: 52.0, estimate: true, source: davies2018, note: "Loihi 1 neuron update (inactive 52 pJ; active 81 pJ), for every update"}
  energy_spike_in_tile_pj: {value: 1.7, estimate: true, source: davies2018, note: "Loihi 1 within-tile spike energy"}
  energy_tile_hop_pj: {value: 3.5, estimate: true, source: davies2018, note: "Loihi 1 3-4 pJ per tile hop (mid value)"}
  energy_calibration: {value: 0.7292, range: [0.3785, 0.9338], source: validate_loihi2, note: "calibration, the one fitted energy factor: each public run's measured dynamic energy per PilotNet-LIF frame (all six of intel_pilotnet_runs, 0.562-1.386 mJ: the same workload, so the Kapoho Point build's runs enter too) over the Loihi 1 per-op sum of that frame, on the chip's own counts (neuron updates as the profiler counts them); value the median, range the spread"}

power:
  static_w_per_chip: {value: 0.2707, range: [0.1781, 0.3817], source: intel_pilotnet_runs, note: "static power of the one chip of the Oheo Gulch board under PilotNet-LIF, its four runs (0.178-0.382 W): value the median, range the spread. The Kapoho Point build's runs do not enter: their board holds more chips, whose share of the static power is not stated"}

anchors:
  # The measurements the calibration figures above were derived from (and are checked against by
  # scripts/validate_loihi2.py and the tests).
  pilotnet_lif_cores: {value: 74, source: intel_pilotnet_log}
  pilotnet_lif_step_us: {value: 152.9, source: intel_pilotnet_run}
  pilotnet_lif_e_dyn_mj: {value: 1.094, source: intel_pilotnet_run}
  # every public run of PilotNet-LIF's benchmark (intel_pilotnet_runs), in one order: the
  # calibration runs of the ranged figures above (scripts/validate_loihi2.py --calibrate)
  pilotnet_lif_run_commits: {value: [b9e3691, baa23ad, b5200e2, 76c8fbb, d24200a, f49e18b], source: intel_pilotnet_runs}
  pilotnet_lif_run_boards: {value: [oheo-gulch, oheo-gulch, oheo-gulch, oheo-gulch, kapoho-point, kapoho-point], source: intel_pilotnet_runs, note: "the last two on a Kapoho Point build"}
  pilotnet_lif_run_frames_per_s: {value: [408.91, 413.76, 414.72, 415.51, 342.29, 343.34], source: intel_pilotnet_runs}
  pilotnet_lif_run_step_us: {value: [152.9, 151.1, 150.7, 150.4, 182.6, 182.0], source: intel_pilotnet_runs}
  pilotnet_lif_run_dynamic_w: {value: [0.4472, 0.4430, 0.4069, 0.2336, 0.4743, 0.4116], source: intel_pilotnet_runs}
  pilotnet_lif_run_static_w: {value: [0.2321, 0.3094, 0.3817, 0.1781, 0.3521, 0.3586], source: intel_pilotnet_runs}
  pilotnet_lif_run_e_dyn_mj: {value: [1.094, 1.071, 0.981, 0.562, 1.386, 1.199], source: intel_pilotnet_runs}
  pilotnet_sdnn_cores: {value: 61, source: intel_pilotnet_log, note: "PilotNet-SDNN notebook (the same stack, input through an adapter)"}
  yolo_kp_conv_cores: {value: 574, source: intel_yolo_kp_tables, note: "the ten conv layers, input through an adapter: 224, 112, 56, 28, 56, 16, 32, 14, 32, 4"}
  yolo_kp_input_cores: {value: 448, source: intel_yolo_kp_tables, note: "the 448x448x3 input layer's delta encoders on cores"}
