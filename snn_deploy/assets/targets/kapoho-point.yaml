# Kapoho Point: an 8-chip Loihi 2 board.
name: kapoho-point
base: chips/loihi2
description: Intel Kapoho Point, eight Loihi 2 chips

sources:
  boards: "Intel Labs, Loihi 2 systems: Oheo Gulch (1 chip), Kapoho Point (8 chips), Hala Point (1152 chips, 140,544 neuro cores, 2,600 W), 2021-2024"

board:
  chips: {value: 8, source: boards}
