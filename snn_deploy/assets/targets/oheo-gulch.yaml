# Oheo Gulch: a one-chip Loihi 2 board (the board of Intel's PilotNet measurements).
name: oheo-gulch
base: chips/loihi2
description: Intel Oheo Gulch, one Loihi 2 chip

sources:
  boards: "Intel Labs, Loihi 2 systems: Oheo Gulch (1 chip), Kapoho Point (8 chips), Hala Point (1152 chips, 140,544 neuro cores, 2,600 W), 2021-2024"

board:
  chips: {value: 1, source: boards}
