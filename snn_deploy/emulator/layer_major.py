"""Layer-major runs: every layer over all the steps of a chunk before the next layer.

Lava's synapses deliver at step t what they computed from the input of step t - 1, so a layer's
spikes at every step depend only on the previous layer's spikes at earlier steps: a run can take
its steps layer by layer instead of step by step, with the same integers (the tests hold the two
schedules to each other and to Lava). That turns each layer's synapse into one batched call over
the chunk's steps, and for a conv layer with its neurons on the CPU it lets the C kernel
``conv_lif_run`` go tile by tile with the tile's ``u``, ``v`` and ``a_in`` in cache over all the
steps, instead of a memory-bound pass over every neuron at every step.

A chunk starts from each layer's state and synapse buffer (``a_in`` of its first step) and leaves
both as the step-by-step schedule would, so chunks and :meth:`Emulator.step` calls mix.
"""

from __future__ import annotations

import numpy as np
import torch

from snn_deploy.emulator import cuba, native
from snn_deploy.emulator.layers import FAST_A_LIMIT, SynapseOutput, Tracking
from snn_deploy.emulator.messages import Sequence, lava_view, pack_masks
from snn_deploy.emulator.synapse import FLOAT32_EXACT

CHUNK_BYTES = 128 << 20  # a chunk's spike masks of one layer (bit masks, 8 bytes per word)
BATCH_BYTES = 64 << 20  # one batched synapse call's output
TILE_NEURONS = 8192  # neurons of a (frame, tile) work item: u, v, a_in stay in L2
INT16_SUMS = 2**15  # binary input and sum |W| below this: every partial sum fits int16
TRACKED_SHARE = 0.5  # conv_lif_tracked where at most this share of the pixels can be touched


def input_sequences(emu, spikes: torch.Tensor | None, x_max: float, batch: int):
    """``chunk(t0, steps)`` -> a LIF first layer's input :class:`Sequence` over those steps
    (None for a bias-driven input layer). ``spikes``: (B, *input_shape, S) as validated by the
    emulator (bool, or int32 values when graded); column ``t % S`` feeds step ``t + 1``."""
    first = emu.specs[0]
    if first.kind == "input":
        return lambda t0, steps: None
    shape = tuple(first.input_shape)
    pixels, channels = int(np.prod(shape[:-1], dtype=np.int64)), shape[-1]
    words = (channels + 63) // 64
    values = masks = time_last = None
    if spikes is None:
        masks = torch.zeros((batch, 1, pixels, words), dtype=torch.int64, device=emu.device)
    elif first.input_message_bits == 0 and not fused(emu, emu.layers[0], x_max=1.0):
        time_last = spikes  # the first layer slices it per step
    elif first.input_message_bits == 0:
        x8 = spikes.contiguous().view(torch.uint8).reshape(batch, pixels, channels, -1)
        masks = _masks_time_last(emu, x8)
    elif spikes.device.type == "cpu" and native.available() and spikes.dtype == torch.int32:
        x32 = spikes.contiguous().reshape(batch, pixels, channels, -1)
        steps = x32.shape[-1]
        masks = emu.workspaces.get("input", (batch, steps, pixels, words), torch.int64)
        values = emu.workspaces.get("input_values", (batch, steps, pixels, channels), torch.int32)
        native.values_time_last(x32, masks, values)  # both, in one pass over the input
    else:
        values = torch.movedim(spikes, -1, 1).to(torch.int32).contiguous()
        values = values.reshape(batch, -1, pixels, channels)
    columns = time_last.shape[-1] if time_last is not None else None
    columns = columns or (masks if masks is not None else values).shape[1]

    def chunk(t0: int, steps: int) -> Sequence:
        seq = Sequence(shape, batch, steps, x_max)
        if time_last is not None:
            seq.time_last = time_last
            seq.columns = torch.remainder(torch.arange(t0, t0 + steps, device=emu.device), columns)
            return seq
        if t0 == 0 and steps == columns:  # the columns as they are, in order
            seq.values, seq.masks = values, masks
            return seq
        index = torch.remainder(torch.arange(t0, t0 + steps, device=emu.device), columns)
        seq.values = None if values is None else values.index_select(1, index)
        seq.masks = None if masks is None else masks.index_select(1, index)
        return seq

    return chunk


def _masks_time_last(emu, x8: torch.Tensor) -> torch.Tensor:
    if x8.device.type == "cpu" and native.available():
        frames, pixels, channels, steps = x8.shape
        shape = (frames, steps, pixels, native.mask_words(channels))
        return native.masks_time_last(x8, emu.workspaces.get("input", shape, torch.int64))
    return pack_masks(torch.movedim(x8, -1, 1))


def chunk_steps(emu, num_steps: int, batch: int) -> int:
    """Steps per chunk: the largest layer's output of a chunk (spike masks, or int32 values of
    a graded layer) within CHUNK_BYTES."""
    per_step = max(1, max(layer.chunk_bytes(batch) for layer in emu.layers))
    return int(max(1, min(num_steps, CHUNK_BYTES // per_step)))


def run_chunk(emu, seq: Sequence | None, t0: int, steps: int, records: list[dict]) -> None:
    """Steps t0 + 1 .. t0 + steps of every layer, layer by layer (``seq``: the first layer's
    input, None for a bias-driven input layer); recorded variables go to
    ``records[i][name][..., t0 : t0 + steps]``."""
    for i, layer in enumerate(emu.layers):
        seq = layer.chunk(emu, seq, t0, steps, records[i], last=i + 1 == len(emu.layers))
    emu.time_step = t0 + steps


def fused(emu, layer, seq: Sequence | None = None, x_max: float | None = None) -> bool:
    """Whether the C kernel takes this LIF layer (input ``seq``, or its largest value
    ``x_max``): a conv on the CPU in sparse mode whose sums are exact in int32 (the condition
    of the step schedule's native conv)."""
    if not (emu.native and emu.mode == "sparse" and layer.spec.kind == "conv"):
        return False
    if x_max is None:
        if seq is None:
            return False
        x_max = seq.x_max
    bound = layer.synapse.unit_bound * x_max
    return bound < FLOAT32_EXACT and x_max < FLOAT32_EXACT


def record_chunk(rec: dict, name: str, value: torch.Tensor, t0: int) -> None:
    """``value`` (B, steps, *lava_shape) into the record's (B, *lava_shape, T) array."""
    value = torch.movedim(value, 1, -1)
    rec[name][..., t0 : t0 + value.shape[-1]] = value


def tiles(rows: torch.Tensor, spec, rows_per_tile: int | None = None) -> torch.Tensor:
    """(n_tiles, 4) int64 work tiles of whole output rows, about TILE_NEURONS neurons each
    (or ``rows_per_tile`` rows): output pixels [p0, p1) and the input pixels [q0, q1) whose
    taps can land there."""
    x_out, y_out, c_out = spec.shape
    per_row = y_out * c_out
    rows_per_tile = rows_per_tile or max(1, TILE_NEURONS // max(per_row, 1))
    r = rows.numpy()
    q, tap = np.nonzero(r >= 0)
    tile = r[q, tap] // y_out // rows_per_tile  # the tile each landing tap falls in
    n_tiles = -(-x_out // rows_per_tile)
    first = np.full(n_tiles, np.iinfo(np.int64).max)
    last = np.full(n_tiles, -1)
    np.minimum.at(first, tile, q)
    np.maximum.at(last, tile, q)
    out = []
    for k, x0 in enumerate(range(0, x_out, rows_per_tile)):
        p0, p1 = x0 * y_out, min(x_out, x0 + rows_per_tile) * y_out
        q0, q1 = (int(first[k]), int(last[k]) + 1) if last[k] >= 0 else (0, 0)
        out.append((p0, p1, q0, q1))
    return torch.as_tensor(np.array(out, dtype=np.int64))


class KernelTables:
    """What ``conv_lif_run`` reads of a conv layer besides its state (built once per layer):
    the work tiles, and the weights in int16 where every sum fits."""

    def __init__(self, rows: torch.Tensor, table: torch.Tensor, syn, spec):
        self.tiles = tiles(rows, spec)
        self.table16 = table.to(torch.int16) if syn.unit_bound < INT16_SUMS else None
        # the output pixels each input pixel's taps reach
        self.landings = (rows.numpy() >= 0).sum(1).astype(np.int64)


def conv_lif_chunk(emu, layer, seq: Sequence, t0: int, rec: dict, want_masks: bool):
    """A LIF conv layer over the chunk in the C kernel (its neurons tile by tile)."""
    i = layer.spec.index
    spec, neurons, syn = layer.spec, layer.neurons, layer.synapse
    rows, table = syn.sparse().native_tables()
    if getattr(syn, "kernel_tables", None) is None:
        syn.kernel_tables = KernelTables(rows, table, syn, spec)
    kt = syn.kernel_tables
    work = kt.tiles
    batch, steps = seq.batch, seq.steps
    x_out, y_out, c_out = spec.shape
    p_out, w_out = x_out * y_out, (c_out + 63) // 64
    masks = seq.spike_masks().contiguous()
    values = seq.values.contiguous() if seq.values is not None else None
    bound = syn.unit_bound * seq.x_max
    a0, small = None, bound < FAST_A_LIMIT  # then no wrap of a_in or u can fire
    if layer.buffer is not None:  # a_in of the first step, computed before the chunk
        buf = layer.buffer
        small = small and buf.bound < FAST_A_LIMIT
        a0 = lava_view(buf.value if buf.kind == "exact32" else buf.a_in()).to(torch.int32)
        a0 = a0.contiguous()
    # the kernel reads a tile's a0 before it writes the tile's a_next: they may share memory
    shape = (batch, x_out, y_out, c_out)
    a_next = a0 if a0 is not None else emu.workspaces.get(f"a_next{i}", shape, torch.int32)
    resets = torch.tensor([neurons.resets_at(t0 + k + 1) for k in range(steps)], dtype=torch.uint8)
    out_masks = None
    if want_masks:  # layers alternate between two mask buffers
        out_masks = emu.workspaces.get(f"masks{i % 2}", (batch, steps, p_out, w_out), torch.int64)
    recs = {
        name: torch.empty((batch, steps, x_out, y_out, c_out), dtype=dtype)
        for name, dtype in (("s", torch.int8), ("u", torch.int32), ("v", torch.int32))
        if name in rec
    }
    u, v = neurons.u, neurons.v  # internal (B, C, x, y) channels-last: memory (B, x, y, C)
    assert u.is_contiguous(memory_format=torch.channels_last) and u.dtype == torch.int32
    bias = neurons.bias_native
    vth = max(min(spec.neuron.vth << cuba.VTH_SHIFT, 2**31 - 1), -(2**31))

    def ptr(t):
        return None if t is None else t.data_ptr()

    args = native.ConvLifArgs(
        T=steps, pixels_in=masks.shape[2], c_in=spec.input_shape[2], words_in=masks.shape[3],
        taps=rows.shape[1], pixels_out=p_out, c_out=c_out, words_out=w_out, frames=batch,
        in_masks=ptr(masks), in_vals=ptr(values), rows=ptr(rows), table=ptr(table),
        table16=ptr(kt.table16 if values is None else None),
        tiles=ptr(work), n_tiles=work.shape[0], a0=ptr(a0), a_next=ptr(a_next), u=ptr(u),
        v=ptr(v), u_mode=neurons.u_mode_native, small=int(small), bias_zero=int(neurons.bias_zero),
        keep_u=ptr(neurons.keep_u_native),
        keep_v=ptr(neurons.keep_v_native), bias=ptr(bias),
        bias_frames=bias.numel() // (p_out * c_out), vth=vth, resets=ptr(resets),
        out_masks=ptr(out_masks), rec_s=ptr(recs.get("s")), rec_u=ptr(recs.get("u")),
        rec_v=ptr(recs.get("v")),
    )  # fmt: skip
    if emu.track_touched and neurons.bias_by_channel and _few_touched(kt, masks, neurons):
        _tracked(emu, args, neurons, work, batch, steps)
    else:
        neurons.tracking = None
        largest = int((work[:, 1] - work[:, 0]).max()) * c_out
        native.conv_lif_run(args, batch * work.shape[0], largest)
    layer.buffer = SynapseOutput(
        a_next.permute(0, 3, 1, 2), "exact32", min(bound, float(cuba.UV_MAX)), bound >= cuba.UV_MAX
    )
    for name, value in recs.items():
        record_chunk(rec, name, value, t0)
    return Sequence(spec.shape, batch, steps, 1.0, masks=out_masks)


def _few_touched(kt: KernelTables, masks: torch.Tensor, neurons) -> bool:
    """Whether at most TRACKED_SHARE of the layer's pixels can be touched after the chunk (a
    bound from the input pixels that carry a spike at some step of it and the output pixels
    their taps reach): then ``conv_lif_tracked`` pays, else every neuron is stepped (the tiled
    ``conv_lif_run`` is faster where nearly all are). Both give the same integers."""
    batch, _, pixels_in, _ = masks.shape
    pixels = batch * int(kt.tiles[-1, 1])
    track = neurons.tracking
    if track is None or track.flags.numel() != pixels:
        return False  # no flags: every pixel counts as touched
    # numpy, one thread: a torch reduction here leaves OpenMP threads spinning on the cores
    # the kernel's threads are about to use
    active = (masks.numpy() != 0).any(-1).any(1)  # (batch, pixels_in)
    # (a 0-d product: numpy 2 converts no 1-element array to a scalar)
    reached = int(active[0] @ kt.landings) if batch == 1 else int((active * kt.landings).sum())
    reached += int(np.count_nonzero(track.flags.numpy()))
    return reached <= TRACKED_SHARE * pixels


def _tracked(emu, args, neurons, parts: torch.Tensor, batch: int, steps: int) -> None:
    """``conv_lif_tracked`` in place of ``conv_lif_run`` (the same integers), over the same
    tiles: only the pixels that input events reach are stepped neuron by neuron."""
    x_out, y_out, c_out = neurons.lava_shape
    pixels = batch * x_out * y_out
    track = neurons.tracking  # valid: _few_touched checked it
    n = pixels * c_out
    acc = emu.workspaces.zeroed("tracked_acc", n, torch.int32)  # each call leaves it zero
    args.tiles, args.n_tiles = parts.data_ptr(), parts.shape[0]
    bg_out = torch.empty_like(track.bg)
    work = pixels * c_out * max(steps, 1)  # an upper bound (what the thread split needs)
    native.conv_lif_tracked(args, batch * parts.shape[0], acc[:n], track.flags, track.bg, bg_out,
                            work)  # fmt: skip
    neurons.tracking = Tracking(track.flags, bg_out)


def step_chunk(emu, layer, seq: Sequence | None, t0: int, steps: int, rec: dict):
    """The step-by-step code of one layer over the chunk, its synapse batched over the steps
    (in sub-chunks of at most BATCH_BYTES of output)."""
    batch = emu.batch or 1
    neurons = layer.neurons
    per_step = batch * int(np.prod(layer.spec.shape, dtype=np.int64)) * 8
    sub = max(1, min(steps, BATCH_BYTES // max(per_step, 1)))
    outs = []
    for k0 in range(0, steps, sub):
        k1 = min(steps, k0 + sub)
        computed = None
        if layer.synapse is not None:
            computed = layer.synapse(seq.frames(k0, k1), seq.x_max, emu.mode, emu.native, None)
        for k in range(k0, k1):
            syn_in = None
            if layer.synapse is not None:
                syn_in = layer.buffer
                if syn_in is None:
                    syn_in = layer.zero_buffer(batch)
                j = k - k0
                value = computed.value[j * batch : (j + 1) * batch]
                layer.buffer = SynapseOutput(value, computed.kind, computed.bound, computed.wrap24)
            s = neurons.step(syn_in, t0 + k + 1)
            outs.append(s)
            layer.record(rec, t0 + k, s)
    return Sequence(layer.spec.shape, batch, steps, 1.0, tensors=outs)
