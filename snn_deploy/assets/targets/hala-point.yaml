# Hala Point: Intel's 1152-chip Loihi 2 system, with its published totals.
name: hala-point
base: chips/loihi2
description: Intel Hala Point, 1152 Loihi 2 chips

sources:
  hala_point: "Intel, 'Intel Builds World's Largest Neuromorphic System' (Hala Point), press release, April 2024: 1152 Loihi 2 chips, 140,544 neuro cores, 1.15 billion neurons, 128 billion synapses, 2,600 W max, 380e12 synaptic ops/s and 240e12 neuron ops/s"

board:
  chips: {value: 1152, source: hala_point}
  neuro_cores: {value: 140544, source: hala_point, note: "published total; the partitioner uses at most chip.usable_neuro_cores per chip"}
  max_power_w: {value: 2600, source: hala_point}
  peak_synops_per_s: {value: 3.8e14, source: hala_point}
  peak_neuron_ops_per_s: {value: 2.4e14, source: hala_point}
  arrangement: {value: [12, 12, 8], estimate: true, source: loihi2_ports, note: "estimate: how Hala Point's 1152 chips are wired is not published; taken as a 3D mesh (the ports of loihi2_ports join neighbours along x, y and z) in a nearly cubic box, 1152 = 12 x 12 x 8 (a cube would be 10.5 a side), so routes stay short"}
  routing: {value: dimension-order, source: davies2018, note: "a message between two chips goes along x, then y, then z over the links of the chips between them: the rule of Loihi's on-chip mesh (davies2018), deterministic and deadlock-free on a mesh; Loihi 2's inter-chip rule is not published (estimate)", estimate: true}
