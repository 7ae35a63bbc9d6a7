# Kapoho Point: an 8-chip Loihi 2 board.
name: kapoho-point
base: chips/loihi2
description: Intel Kapoho Point, eight Loihi 2 chips

sources:
  boards: "Intel Labs, Loihi 2 systems: Oheo Gulch (1 chip), Kapoho Point (8 chips), Hala Point (1152 chips, 140,544 neuro cores, 2,600 W), 2021-2024"

board:
  chips: {value: 8, source: boards}
  arrangement: {value: [4, 2, 1], estimate: true, source: boards, note: "estimate: the board's chip-to-chip wiring is not published; its eight chips taken as a 4 x 2 grid (the board photo shows them in two rows), each linked to its neighbours by the PIO ports (loihi2_ports)"}
  routing: {value: dimension-order, source: davies2018, note: "a message between two chips goes along x, then y, then z over the links of the chips between them: the rule of Loihi's on-chip mesh (davies2018), deterministic and deadlock-free on a mesh; Loihi 2's inter-chip rule is not published (estimate)", estimate: true}
