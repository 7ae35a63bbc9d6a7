"""The board as a mesh of chips: where each chip sits, its links and the route between two chips.

A board's chips sit in a box of (x, y, z) positions (the target's ``board.arrangement``); each
chip has a chip-to-chip link to each neighbour along x, y and z (Loihi 2's six PIO ports), one
per direction, so every pair of neighbours is joined by two directed links.

**Placement** (which chip holds chip number k of the partitioner): the partitioner fills chips
in layer order (``snn_deploy.compiler.partition``: cores along each chip's snake, then the next
chip), and chip k sits at the k-th position of a snake (boustrophedon) path through the box:
x back and forth along each row, the rows back and forth in each plane, plane after plane. So
chips k and k + 1 are always neighbours and consecutive layers sit on the same or nearby chips.

**Routing** (``board.routing``: ``dimension-order``): a message from chip a to chip b goes along
x to b's column, then along y, then along z, over every link between; the rule of Loihi's
on-chip mesh (Davies 2018), deterministic, and deadlock-free on a mesh.

``link_incidence(pairs, box)`` turns the (source chip, destination chip) pairs a run's messages
travel between into a sparse matrix (pairs x directed links): messages per pair times it gives
every link's load, all at once (no per-message Python).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import sparse

# the six directions of a chip's links: +x, -x, +y, -y, +z, -z
DIRECTIONS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


def chip_position(chip: int, box: Sequence[int]) -> tuple[int, int, int]:
    """The (x, y, z) position of chip number ``chip`` on the snake path through ``box``."""
    nx, ny, nz = box
    if not 0 <= chip < nx * ny * nz:
        raise ValueError(f"chip {chip} is not on a board of {nx} x {ny} x {nz} chips")
    row, x = divmod(chip, nx)  # rows counted over the whole board
    z, y = divmod(row, ny)
    if row % 2:
        x = nx - 1 - x  # every other row runs back, so a row starts where the last ended
    if z % 2:
        y = ny - 1 - y  # and every other plane, so a plane starts where the last ended
    return x, y, z


def chip_positions(chips: int, box: Sequence[int]) -> np.ndarray:
    """(chips, 3) positions of chips 0 .. chips - 1."""
    return np.array([chip_position(k, box) for k in range(chips)], np.int64).reshape(-1, 3)


def chip_at(box: Sequence[int]) -> dict[tuple[int, int, int], int]:
    return {chip_position(k, box): k for k in range(int(np.prod(box)))}


def route(a: int, b: int, box: Sequence[int]) -> list[tuple[int, int]]:
    """The directed links (from chip, to chip) of a message from chip ``a`` to chip ``b``:
    dimension order, x then y then z."""
    where = chip_at(box)
    return _route(a, b, where, {k: p for p, k in where.items()})


def _route(a: int, b: int, where: dict, pos_of: dict) -> list[tuple[int, int]]:
    pos, end = list(pos_of[a]), pos_of[b]
    links = []
    for axis in range(3):
        step = 1 if end[axis] > pos[axis] else -1
        while pos[axis] != end[axis]:
            here = where[tuple(pos)]
            pos[axis] += step
            links.append((here, where[tuple(pos)]))
    return links


def link_incidence(
    pairs: np.ndarray, box: Sequence[int]
) -> tuple[sparse.csr_matrix, list[tuple[int, int]]]:
    """(P, L) 0/1 matrix: pair p's route crosses link l; and the L links (from chip, to chip)
    that some route crosses, in a fixed order (by from chip, then to chip)."""
    where = chip_at(box)
    pos_of = {k: p for p, k in where.items()}
    pairs = np.asarray(pairs, np.int64).reshape(-1, 2)
    rows, links = [], []
    for p, (a, b) in enumerate(pairs.tolist()):
        hops = _route(a, b, where, pos_of)
        rows += [p] * len(hops)
        links += hops
    order = sorted(set(links))
    index = {link: i for i, link in enumerate(order)}
    cols = [index[link] for link in links]
    data = np.ones(len(rows), np.float64)
    return sparse.csr_matrix((data, (rows, cols)), shape=(len(pairs), len(order))), order
