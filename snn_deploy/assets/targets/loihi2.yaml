# The default Loihi 2 target: the 8-chip Kapoho Point board under the name `loihi2`.
name: loihi2
base: kapoho-point
description: Intel Loihi 2 (Kapoho Point board, 8 chips), simulated by Lava's CPU backend (fixed_pt)
