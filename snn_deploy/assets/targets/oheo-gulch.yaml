# Oheo Gulch: a one-chip Loihi 2 board (the board of Intel's PilotNet measurements).
name: oheo-gulch
base: chips/loihi2
description: Intel Oheo Gulch, one Loihi 2 chip

sources:
  boards: "Intel Labs, Loihi 2 systems: Oheo Gulch (1 chip), Kapoho Point (8 chips), Hala Point (1152 chips, 140,544 neuro cores, 2,600 W), 2021-2024"

board:
  chips: {value: 1, source: boards}
  routing: {value: dimension-order, source: davies2018, note: "a message between two chips goes along x, then y, then z over the links of the chips between them: the rule of Loihi's on-chip mesh (davies2018), deterministic and deadlock-free on a mesh; Loihi 2's inter-chip rule is not published (estimate)", estimate: true}
