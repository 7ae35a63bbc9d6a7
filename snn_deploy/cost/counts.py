"""Operation counts of a run: SynOps, neuron updates, spike messages and tile hops per layer/core.

Fed one time step at a time with the network input and every layer's output spikes (from the
emulator, Lava or any other source), ``ActivityCounter`` counts, per frame and step:

- ``in_events``: nonzero inputs arriving at the layer (spikes, or graded input payloads);
- ``synops``: synaptic ops = sum over input events of their fan-out (``LayerGeometry.fanout_map``:
  kernel taps times output channels per group, fewer at the borders); split per core by the
  synapses landing on the core's neurons;
- ``out_spikes`` (also per core, ``out_spikes_core``); ``host_spikes`` for tap layers (their
  spikes leave the chip for the host);
- ``messages``: one spike message per (spike, destination core that holds a neuron it feeds);
- ``hops``: mesh hops of those messages (the Manhattan distance of the cores' mesh positions);
  ``pair_messages``: messages whose destination is on another chip, per (source chip,
  destination chip) pair of ``chip_pairs`` (for the chip links over the board's mesh), and
  ``pair_messages_chip`` the same under the other rule, one message per (spike, destination
  chip other than its own), reported beside the chosen rule (Loihi 2's is not published);
  ``chip_crossings`` / ``chip_crossings_out`` / ``chip_crossings_chip_out`` are their sums (all,
  by sending chip);
- ``adapter_messages``: messages of an input layer that runs in an input adapter off the chip
  (no cores): they enter the board at its first chip's link (and count as crossings from that
  chip when their destination core is on another one).

``observe`` takes spikes (nonzero = a message); ``observe_rates`` takes, instead, the probability
that each neuron sends a message at a step (an *assumed* activity) and counts the expected
operations: every count is linear in the messages, so the same code gives expectations (floats).

Every neuron is updated every step (Loihi services all compartments each time step), so neuron
updates are ``neurons x steps``. Ops are counted at the step the spike is sent; Lava's one-step
delay per layer moves them by a step but changes no total.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from snn_deploy.cost.coremap import CoreSlices
from snn_deploy.netx import LayerGeometry
from snn_deploy.netx.geometry import box


@dataclass
class LayerCounts:
    """Counts of one layer over a run: arrays are (frames, steps), ``synops_core`` is
    (frames, steps, cores)."""

    geometry: LayerGeometry
    neurons_core: np.ndarray
    in_events: np.ndarray
    synops: np.ndarray
    synops_core: np.ndarray
    out_spikes: np.ndarray
    host_spikes: np.ndarray
    messages: np.ndarray
    hops: np.ndarray
    chip_crossings: np.ndarray
    chip_crossings_out: np.ndarray  # (frames, steps, chips): by sending chip
    out_spikes_core: np.ndarray | None = None  # (frames, steps, cores): spikes each core sends
    channels_core: np.ndarray | None = None  # (cores,): output channels of each core's tile
    adapter_messages: np.ndarray | None = None  # (frames, steps): from an off-chip input adapter
    chip_crossings_chip_out: np.ndarray | None = None  # (frames, steps, chips): per dest. chip
    stored_bits: int | None = None  # bits a weight takes in synaptic memory (the core map's)
    synops_in_bounds: np.ndarray | None = None  # (frames, steps): taps that land on neurons
    # the (source chip, destination chip) pairs, source != destination, that this layer's
    # messages travel between, and the messages per pair: per destination core (the rule in
    # use) and per destination chip (the other rule), (frames, steps, pairs)
    chip_pairs: np.ndarray | None = None
    pair_messages: np.ndarray | None = None
    pair_messages_chip: np.ndarray | None = None
    allocated_core: np.ndarray | None = None  # (cores,): compartments allocated on each core

    @property
    def cores(self) -> int:
        return int(self.neurons_core.size)

    @property
    def neuron_updates(self) -> np.ndarray:
        """(frames, steps) neurons updated on the chip: all of them, every step (none for an
        input layer in an adapter)."""
        on_chip = self.geometry.neurons if self.cores else 0
        return np.full(self.synops.shape, on_chip, dtype=np.int64)

    @property
    def macs(self) -> float:
        """Synaptic ops that multiply (graded input payloads), over the whole run (not floored:
        expected counts at an assumed activity are fractional, as SynOps are)."""
        return float(self.synops.sum()) if self.geometry.graded_input else 0.0

    @property
    def acs(self) -> float:
        """Synaptic ops that only accumulate (binary input spikes), over the whole run."""
        return 0.0 if self.geometry.graded_input else float(self.synops.sum())

    @property
    def sparsity(self) -> float:
        """1 - output spikes / (neurons x steps): the fraction of silent neuron-steps."""
        total = self.geometry.neurons * self.out_spikes.size
        return 1.0 - float(self.out_spikes.sum()) / total if total else 1.0


@dataclass
class RunCounts:
    """All layers' counts; ``frames`` x ``steps`` observed."""

    layers: list[LayerCounts]
    frames: int
    steps: int
    taps: tuple[int, ...] = ()
    basis: str = "measured"  # counted from spikes, or "assumed" (expected at assumed rates)
    entry_chip: int = 0  # the chip the board's input enters by (an adapter's messages)

    @property
    def synops_per_frame(self) -> float:
        return float(sum(lc.synops.sum() for lc in self.layers)) / max(self.frames, 1)

    @property
    def synops_in_bounds_per_frame(self) -> float:
        """SynOps without the taps into the padding (equal to ``synops_per_frame`` for a run;
        below it at an assumed activity, which counts every event's nominal fan-out)."""
        return float(sum(lc.synops_in_bounds.sum() for lc in self.layers)) / max(self.frames, 1)

    @property
    def spiking_sparsity(self) -> float:
        """Activation sparsity over the spiking layers (all but a pass-through input layer)."""
        spiking = [lc for lc in self.layers if lc.geometry.kind != "input"] or self.layers
        spikes = sum(float(lc.out_spikes.sum()) for lc in spiking)
        slots = sum(lc.geometry.neurons * lc.out_spikes.size for lc in spiking)
        return 1.0 - spikes / slots if slots else 1.0


@dataclass
class _Routing:
    """What a spike of a layer costs on its way to the next layer's cores, per source unit (a
    position (x, y) and a run of channels held by one core: every spike of a unit goes to the
    same destination cores)."""

    segments: np.ndarray  # the channel starts of the units
    messages: np.ndarray  # (units,) messages a spike sends (one per destination core)
    hops: np.ndarray  # (units,) their mesh hops
    pairs: np.ndarray  # (P, 2) (source chip, destination chip) pairs, source != destination
    pair_map: object  # scipy CSR (P, units): messages a spike sends over each pair
    pair_map_chip: object  # the same, one message per destination chip (1 where any)
    adapter: bool = False  # the source layer runs in an input adapter (its messages enter a link)


@dataclass
class _Frame:
    in_events: list = field(default_factory=list)
    synops: list = field(default_factory=list)
    synops_core: list = field(default_factory=list)
    out_spikes: list = field(default_factory=list)
    host_spikes: list = field(default_factory=list)
    messages: list = field(default_factory=list)
    hops: list = field(default_factory=list)
    out_spikes_core: list = field(default_factory=list)
    adapter_messages: list = field(default_factory=list)
    synops_in_bounds: list = field(default_factory=list)
    pair_messages: list = field(default_factory=list)
    pair_messages_chip: list = field(default_factory=list)


def _axis_footprint(g: LayerGeometry, axis: int, rng: tuple[int, int], n_in: int) -> np.ndarray:
    """(n_in,) bool: the input coordinates on ``axis`` that a conv layer's outputs
    ``rng[0] <= i < rng[1]`` read (``x = x' * s - p + k * d`` inside the input)."""
    out = np.zeros(n_in, bool)
    i = np.arange(*rng)
    k, s, p, d = g.kernel[axis], g.stride[axis], g.padding[axis], g.dilation[axis]
    for tap in range(k):
        pos = i * s - p + tap * d
        out[pos[(pos >= 0) & (pos < n_in)]] = True
    return out


def _spans(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of a (rows, n) bool mask: its first and last True (n and -1 where none)."""
    n = mask.shape[1]
    anyv = mask.any(axis=1)
    first = np.where(anyv, mask.argmax(axis=1), n)
    last = np.where(anyv, n - 1 - mask[:, ::-1].argmax(axis=1), -1)
    return first, last


def _pair_maps(rows, keys, counts, units: int, chips: int):
    """The sparse (pairs x units) maps: messages a spike of each unit sends between each chip
    pair (per destination core), and 1 where it reaches the pair's chip (per destination
    chip)."""
    from scipy import sparse

    cat = [np.concatenate(a) if a else np.zeros(0) for a in (rows, keys, counts)]
    rows, keys, counts = cat[0].astype(np.int64), cat[1].astype(np.int64), cat[2]
    uniq, col = np.unique(keys, return_inverse=True)
    pairs = np.stack([uniq // chips, uniq % chips], axis=1).astype(np.int64)
    shape = (len(uniq), units)
    pair_map = sparse.csr_matrix((counts.astype(np.float64), (col, rows)), shape=shape)
    reach = sparse.csr_matrix((np.ones(len(rows)), (col, rows)), shape=shape)
    return pairs, pair_map, reach


def _by_source_chip(pair_messages: np.ndarray, pairs: np.ndarray, chips: int) -> np.ndarray:
    """(frames, steps, chips): the messages each chip sends to other chips."""
    onehot = np.zeros((len(pairs), chips))
    onehot[np.arange(len(pairs)), pairs[:, 0]] = 1.0
    return (pair_messages @ onehot).astype(pair_messages.dtype)


def _unit_box_sums(units: np.ndarray, boxes: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Per core: the sum of ``units`` (x, y, segment) over its (x, y) box and its run of
    segments ``segments[k] = (first, end)``, from one integral image."""
    if not len(boxes):
        return np.zeros(0)
    integral = np.zeros(tuple(n + 1 for n in units.shape))
    integral[1:, 1:, 1:] = units.cumsum(0).cumsum(1).cumsum(2)
    x0, x1, y0, y1 = boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3]
    s0, s1 = segments[:, 0], segments[:, 1]
    return (integral[x1, y1, s1] - integral[x0, y1, s1] - integral[x1, y0, s1]
            - integral[x1, y1, s0] + integral[x0, y0, s1] + integral[x0, y1, s0]
            + integral[x1, y0, s0] - integral[x0, y0, s0])  # fmt: skip


class ActivityCounter:
    """Counts operations step by step; see the module docstring for what each count means.

    ``taps``: indices of the layers whose spikes the host reads.
    """

    def __init__(
        self, layers: Sequence[LayerGeometry], core_map: CoreSlices, taps: Sequence[int] = ()
    ) -> None:
        core_map.validate(layers)
        self.layers = list(layers)
        self.core_map = core_map
        self.taps = tuple(int(t) for t in taps)
        # per layer: (K, 6) boxes x0, x1, y0, y1, f0, f1 of its cores
        self._boxes = [
            np.array([[*c.x, *c.y, *c.f] for c in cores], dtype=np.int64).reshape(-1, 6)
            for cores in core_map.layers
        ]
        self._fanout = [g.fanout_map() for g in self.layers]
        # per layer, the channel starts of its units (a run of channels held by one core) and
        # each core's unit: a core's box is its (x, y) range in one segment
        self._segments = [
            np.array(sorted({f for c in cores for f in c.f} - {box(g.out_shape)[2]} or {0}))
            for g, cores in zip(self.layers, core_map.layers, strict=True)
        ]
        self._core_segments = [
            np.searchsorted(seg, [c.f for c in cores]).reshape(-1, 2).astype(np.int64)
            for seg, cores in zip(self._segments, core_map.layers, strict=True)
        ]
        self.num_chips = 1 + max(c.chip for cores in core_map.layers for c in cores)
        self._routing = [self._route(i) for i in range(len(self.layers))]
        self._frames: list[list[_Frame]] = []
        self._current: list[_Frame] | None = None
        self._expected: bool | None = None  # observe (spikes) or observe_rates (expectations)

    # -- set-up --------------------------------------------------------------------------
    def _route(self, i: int) -> _Routing | None:
        """What a spike of layer ``i`` costs on its way to layer ``i + 1``'s cores: for each
        source core, the destination cores its box of positions reaches (a conv layer's
        footprint of a box is the product of one footprint per axis), then per source unit the
        messages, hops and messages per chip pair. Each source core looks only at the
        destination cores it can reach, so a layer of thousands of cores is set up in seconds."""
        if i + 1 >= len(self.layers):
            return None
        src_cores = self.core_map.layers[i]
        dst_cores = self.core_map.layers[i + 1]
        nxt = self.layers[i + 1]
        shape = box(self.layers[i].out_shape)
        adapter = self.core_map.adapter(i)
        if adapter:
            # one virtual source at the board's input link: no mesh hops counted, messages to
            # cores on another chip than the first travel from it
            entry = self.core_map.first_chip
            sources = [((0, shape[0]), (0, shape[1]), (0, 1), entry, None)]
        else:
            runs = self._core_segments[i]
            sources = [(c.x, c.y, tuple(r), c.chip, c.position)
                       for c, r in zip(src_cores, runs.tolist(), strict=True)]  # fmt: skip
        segments = self._segments[i]
        dst_chip = np.array([b.chip for b in dst_cores], np.int64)
        dst_pos = np.array([b.position for b in dst_cores], np.int64).reshape(-1, 2)
        if nxt.kind == "conv":
            fx = np.array([_axis_footprint(nxt, 0, b.x, shape[0]) for b in dst_cores])
            fy = np.array([_axis_footprint(nxt, 1, b.y, shape[1]) for b in dst_cores])
        else:  # dense (or 1:1 input) layers: every destination core takes every spike
            fx = np.ones((len(dst_cores), shape[0]), bool)
            fy = np.ones((len(dst_cores), shape[1]), bool)
        span = [_spans(fx), _spans(fy)]
        units = (shape[0], shape[1], len(segments))
        messages, hops = np.zeros(units), np.zeros(units)
        rows, keys, counts = [], [], []
        index = np.arange(int(np.prod(units))).reshape(units)
        for (x0, x1), (y0, y1), seg, chip, pos in sources:
            near = np.flatnonzero((span[0][0] < x1) & (span[0][1] >= x0)
                                  & (span[1][0] < y1) & (span[1][1] >= y0))  # fmt: skip
            if not near.size:
                continue
            gx = fx[near, x0:x1].astype(np.float64)  # (d, w)
            gy = fy[near, y0:y1].astype(np.float64)  # (d, h)
            s0, s1 = seg
            messages[x0:x1, y0:y1, s0:s1] = (gx.T @ gy)[:, :, None]
            if pos is not None:
                dist = np.abs(dst_pos[near] - np.asarray(pos)).sum(axis=1)
                hops[x0:x1, y0:y1, s0:s1] = ((gx * dist[:, None]).T @ gy)[:, :, None]
            cells = index[x0:x1, y0:y1, s0:s1].reshape(-1, s1 - s0)
            for c in np.unique(dst_chip[near]):
                if c == chip:
                    continue
                on = dst_chip[near] == c
                m = np.repeat((gx[on].T @ gy[on]).reshape(-1, 1), s1 - s0, axis=1).ravel()
                hit = m > 0
                rows.append(cells.ravel()[hit])
                keys.append(np.full(int(hit.sum()), chip * self.num_chips + c, np.int64))
                counts.append(m[hit])
        pairs, pair_map, pair_map_chip = _pair_maps(rows, keys, counts, index.size, self.num_chips)
        return _Routing(segments, messages.ravel(), hops.ravel(), pairs, pair_map,
                        pair_map_chip, adapter)  # fmt: skip

    # -- stepping ------------------------------------------------------------------------
    def begin_frame(self) -> None:
        if self._current is not None:
            self.end_frame()
        self._current = [_Frame() for _ in self.layers]

    def end_frame(self) -> None:
        if self._current is not None:
            self._frames.append(self._current)
            self._current = None

    def finished_frames(self) -> list:
        """The counts of the frames observed so far (for :meth:`add_frames` of the counter that
        sums frames counted elsewhere, a worker process)."""
        self.end_frame()
        return list(self._frames)

    def add_frames(self, frames: Sequence) -> None:
        """Frames counted by another counter of the same layers and core map
        (:meth:`finished_frames`), appended in the order given."""
        self.end_frame()
        if self._expected:
            raise ValueError("a counter takes spikes (observe) or rates (observe_rates), not both")
        self._expected = False
        self._frames.extend(frames)

    def observe(self, network_input: np.ndarray, outputs: Sequence[np.ndarray]) -> None:
        """One time step: the input to layer 0 and every layer's output (any shape with the
        layer's number of elements, in its (x, y, c) C order; nonzero = spike)."""
        self._mode(expected=False, n=len(outputs))
        for i, g in enumerate(self.layers):
            src = network_input if i == 0 else outputs[i - 1]
            active_in = np.asarray(src).reshape(g.in_shape) != 0
            active_out = np.asarray(outputs[i]).reshape(g.out_shape) != 0
            self._count_layer(i, g, active_in, active_out)

    def observe_rates(self, input_rate, layer_rates: Sequence, steps: int = 1) -> None:
        """``steps`` time steps at an assumed activity: ``input_rate`` (the probability that
        each input to layer 0 carries an event) and ``layer_rates[i]`` (that each neuron of
        layer ``i`` sends a message), scalars or arrays broadcastable to the shapes. Counts are
        the expected values (the same at every step)."""
        self._mode(expected=True, n=len(layer_rates))
        rates = [np.broadcast_to(np.asarray(input_rate, np.float64), self.layers[0].in_shape)]
        rates += [
            np.broadcast_to(np.asarray(r, np.float64), g.out_shape)
            for r, g in zip(layer_rates, self.layers, strict=True)
        ]
        for i, g in enumerate(self.layers):
            self._count_layer(i, g, rates[i].reshape(g.in_shape), rates[i + 1].reshape(g.out_shape))
        for fr in self._current:
            for values in vars(fr).values():
                values.extend(values[-1:] * (steps - 1))

    def _mode(self, expected: bool, n: int) -> None:
        if self._expected is not None and self._expected != expected:
            raise ValueError("a counter takes spikes (observe) or rates (observe_rates), not both")
        self._expected = expected
        if self._current is None:
            self.begin_frame()
        if n != len(self.layers):
            raise ValueError(f"observe() needs {len(self.layers)} layer outputs, got {n}")

    def _count_layer(self, i: int, g: LayerGeometry, active_in, active_out) -> None:
        fr = self._current[i]
        boxes = self._boxes[i]
        num = float if self._expected else int
        n_events = num(active_in.sum())
        if g.kind == "conv":
            count_xy = active_in.sum(axis=2, dtype=np.float64 if self._expected else np.int64)
            synops = num((count_xy * self._fanout[i]).sum())
            core = self._conv_core_synops(g, active_in, count_xy, boxes)
            if self._expected and synops > 0:
                # An assumed activity is priced the way activity estimates are made (Intel's
                # benchmark notebooks): every event against its layer's nominal fan-out, so
                # SynOps = input activity x MACs, taps into the padding included. A run counts
                # only the taps that land on neurons (``synops_in_bounds`` keeps that figure).
                nominal = float(active_in.mean()) * g.dense_macs
                fr.synops_in_bounds.append(synops)
                core = core * (nominal / synops)
                synops = nominal
            else:
                fr.synops_in_bounds.append(synops)
        elif g.kind == "dense":
            synops = n_events * g.neurons
            core = (boxes[:, 5] - boxes[:, 4]) * n_events
            fr.synops_in_bounds.append(synops)
        else:  # input layer: one synapse per neuron (none on the chip in an adapter)
            synops = n_events if len(boxes) else 0
            core = [num(active_in[b[0] : b[1], b[2] : b[3], b[4] : b[5]].sum()) for b in boxes]
            fr.synops_in_bounds.append(synops)
        route = self._routing[i]
        # spikes per unit (a position and a run of channels held by one core): each core's
        # spikes are box sums of them, and every count between cores and chips a product
        unit_spikes = np.add.reduceat(
            active_out.reshape(box(g.out_shape)),
            self._segments[i],
            axis=2,
            dtype=np.float64 if self._expected else np.int32,
        )
        unit_spikes = unit_spikes.astype(np.float64)  # fmt: skip
        n_out = num(round(float(unit_spikes.sum()), 9))
        if route is None or n_out == 0:
            messages = hops = 0
            n_pairs = 0 if route is None else len(route.pairs)
            pair = pair_chip = np.zeros(n_pairs)
        else:
            units = unit_spikes.ravel()
            messages = num(round(float(units @ route.messages), 9))
            hops = num(round(float(units @ route.hops), 9))
            pair = route.pair_map @ units
            pair_chip = route.pair_map_chip @ units
        fr.pair_messages.append(pair)
        fr.pair_messages_chip.append(pair_chip)
        fr.in_events.append(n_events)
        fr.synops.append(synops)
        fr.synops_core.append(np.asarray(core, dtype=np.float64 if self._expected else np.int64))
        fr.out_spikes.append(n_out)
        core_spikes = _unit_box_sums(unit_spikes, boxes, self._core_segments[i])
        fr.out_spikes_core.append(core_spikes if self._expected else core_spikes.astype(np.int64))
        fr.host_spikes.append(n_out if i in self.taps else 0)
        fr.messages.append(messages)
        fr.hops.append(hops)
        fr.adapter_messages.append(messages if route is not None and route.adapter else 0)

    @staticmethod
    def _conv_core_synops(g, active_in, count_xy, boxes) -> np.ndarray:
        """Synaptic ops landing on each core's neuron box: every neuron at output position
        (x', y') of a group receives the input events of its window in that group."""

        def box_sums(received: np.ndarray) -> np.ndarray:
            integral = np.zeros((received.shape[0] + 1, received.shape[1] + 1), received.dtype)
            integral[1:, 1:] = received.cumsum(0).cumsum(1)
            x0, x1, y0, y1 = boxes[:, 0], boxes[:, 1], boxes[:, 2], boxes[:, 3]
            return integral[x1, y1] - integral[x0, y1] - integral[x1, y0] + integral[x0, y0]

        f0, f1 = boxes[:, 4], boxes[:, 5]
        if g.groups == 1:
            return box_sums(g.received(count_xy)) * (f1 - f0)
        ci, co = g.in_shape[2] // g.groups, g.out_shape[2] // g.groups
        total = np.zeros(len(boxes), count_xy.dtype)
        for k in range(g.groups):
            received = g.received(active_in[:, :, k * ci : (k + 1) * ci].sum(axis=2))
            channels = np.clip(np.minimum(f1, (k + 1) * co) - np.maximum(f0, k * co), 0, None)
            total += box_sums(received) * channels
        return total

    # -- result --------------------------------------------------------------------------
    def result(self) -> RunCounts:
        self.end_frame()
        if not self._frames:
            raise ValueError("no frames observed")
        steps = {len(fr[0].synops) for fr in self._frames}
        if len(steps) != 1:
            raise ValueError(f"frames have different step counts: {sorted(steps)}")
        out = []
        dtype = np.float64 if self._expected else np.int64
        for i, g in enumerate(self.layers):
            per = [fr[i] for fr in self._frames]

            def stack(name: str, per=per) -> np.ndarray:
                return np.array([getattr(f, name) for f in per], dtype=dtype)

            def stack_core(name: str, per=per) -> np.ndarray:
                return np.array([np.stack(getattr(f, name)) for f in per], dtype)

            route = self._routing[i]
            pairs = route.pairs if route is not None else np.zeros((0, 2), np.int64)
            pair_msgs = stack_core("pair_messages").astype(dtype)
            pair_chip = stack_core("pair_messages_chip").astype(dtype)
            out.append(
                LayerCounts(
                    geometry=g,
                    neurons_core=np.array([c.neurons for c in self.core_map.layers[i]]),
                    channels_core=np.array([c.f[1] - c.f[0] for c in self.core_map.layers[i]]),
                    in_events=stack("in_events"),
                    synops=stack("synops"),
                    synops_core=stack_core("synops_core"),
                    out_spikes=stack("out_spikes"),
                    host_spikes=stack("host_spikes"),
                    messages=stack("messages"),
                    hops=stack("hops"),
                    chip_crossings=pair_msgs.sum(axis=2),
                    chip_crossings_out=_by_source_chip(pair_msgs, pairs, self.num_chips),
                    out_spikes_core=stack_core("out_spikes_core"),
                    adapter_messages=stack("adapter_messages"),
                    stored_bits=self.core_map.layer_stored_bits(i),
                    chip_crossings_chip_out=_by_source_chip(pair_chip, pairs, self.num_chips),
                    synops_in_bounds=stack("synops_in_bounds"),
                    chip_pairs=pairs,
                    pair_messages=pair_msgs,
                    pair_messages_chip=pair_chip,
                    allocated_core=np.array(
                        [self.core_map.allocated(i)] * len(self.core_map.layers[i]), np.int64
                    ),
                )
            )
        basis = "assumed" if self._expected else "measured"
        return RunCounts(out, len(self._frames), steps.pop(), self.taps, basis,
                         self.core_map.first_chip)  # fmt: skip
