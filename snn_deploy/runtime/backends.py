"""Backends by name behind one interface (Lava's split: the process is the DEPLOY's
``backbone.net``; a backend is how it runs, picked from a registry by name).

Every backend streams one frame at a time: ``reset()`` at the start of a frame, then ``step(x)``
once per time step with that step's input payload in netx (x, y, c) order (floats straight from
the SpikeCloud encoding, or None for a step without input); it returns every layer's spikes of
that step, each in its layer's (x, y, c) order. ``delay_per_layer`` says whether the backbone
keeps Lava's one step of delay per layer (then the taps read the windows of the manifest's
schedule) or computes all layers in the same step.

Backends:

- ``emulator``: the project's bit-exact emulator of Lava's fixed-point models
  (``snn_deploy.emulator.Emulator``), CPU or CUDA. What the deployment computes, spike for spike.
  With ``whole_frame=True`` it does not stream: ``run_frame`` runs the frame's steps at once
  (``Emulator.run``, sparse mode on the CPU: the layer-major C kernels), the same integers
  faster (``docs/emulator.md``), for the callers that need no per-scanline timing (``eval``).
- ``lava``: Lava's own CPU simulation (``Loihi2SimCfg``, ``fixed_pt``) through the verifier's
  runner; the reference, slow. The Lava runtime is always stopped (``close``).
- ``torch``: the float SCNet of the checkpoint the deployment was compiled from, in single-step
  mode (the paper's end-to-end GPU recipe, III-F1): no quantisation and no per-layer delay, so
  its spikes are close to, not equal to, the deployed ones, and a frame ends with its last
  scanline's update (no flush steps: ``stream.frame_steps``). It is there to time the GPU recipe
  and to compare the float model with the deployed one.
"""

from __future__ import annotations

import abc
from collections.abc import Callable, Sequence

import numpy as np

from snn_deploy.deploy import Deployment
from snn_deploy.errors import UserError
from snn_deploy.lava.env import require_lava
from snn_deploy.lava.run import run_netx
from snn_deploy.models.checkpoint import load_checkpoint


def to_numpy(x) -> np.ndarray:
    if hasattr(x, "detach"):
        return x.detach().cpu().numpy()
    return np.asarray(x)


class Backbone(abc.ABC):
    """One deployed backbone, stepped one time step at a time."""

    name: str = ""
    delay_per_layer: bool = True

    def __init__(self, deployment: Deployment, device: str, **options) -> None:
        self.deployment = deployment
        self.device = device
        if options:
            raise UserError(f"the {self.name} backend takes no option(s) {sorted(options)}")

    @abc.abstractmethod
    def reset(self) -> None:
        """Zero all state: a new frame starts."""

    @abc.abstractmethod
    def step(self, payload: np.ndarray | None) -> Sequence:
        """One time step; ``payload`` (x, y, c) float32 or None. Returns every layer's spikes."""

    streams: bool = True  # False: the backend can only run whole frames (``run_frame``)

    def run_frame(self, payloads: Sequence[np.ndarray | None], on_step=None,
                  layers=None) -> list[Sequence]:  # fmt: skip
        """Reset, then one ``step`` per payload; ``on_step(t, outputs)`` after each step (the
        runtime times scanline updates there). Returns every step's outputs. ``layers``: the
        layers whose outputs the caller reads (None: all); a whole-frame backend may give None
        for the others."""
        self.reset()
        out = []
        for t, p in enumerate(payloads):
            spikes = self.step(p)
            if on_step is not None:
                on_step(t, spikes)
            out.append(spikes)
        return out

    def close(self) -> None:  # noqa: B027 - optional hook, most backends hold nothing
        """Release what the backend holds (processes, GPU memory)."""

    def __enter__(self) -> Backbone:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_REGISTRY: dict[str, Callable[[Deployment, str], Backbone]] = {}


def register(name: str):
    """Class decorator: make a backend available under ``name``."""

    def deco(cls):
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return deco


def available_backends() -> list[str]:
    return sorted(_REGISTRY)


def get_backend(name: str, deployment: Deployment, device: str = "cpu", **options) -> Backbone:
    """The backend ``name`` for ``deployment`` on the torch ``device`` (checked by the CLI's
    ``check_device``: cpu, cuda or cuda:N); ``options`` go to the backend (``checkpoint=`` for
    torch)."""
    if name not in _REGISTRY:
        raise UserError(f"unknown backend '{name}' (known: {', '.join(available_backends())})")
    return _REGISTRY[name](deployment, device, **options)


@register("emulator")
class EmulatorBackbone(Backbone):
    """``snn_deploy.emulator.Emulator`` streaming (``reset_state`` / ``step``), or, with
    ``whole_frame``, one ``Emulator.run`` per frame."""

    delay_per_layer = True

    def __init__(self, deployment: Deployment, device: str, mode: str | None = None,
                 whole_frame: bool = False, **options) -> None:  # fmt: skip
        """``mode``: the emulator's ``dense`` or ``sparse`` synapses (same integers; default
        ``sparse`` for a whole frame on the CPU, where the fused C kernel takes it, else
        ``dense``). ``whole_frame``: run whole frames only (``streams`` False)."""
        super().__init__(deployment, device, **options)
        if mode is None:
            mode = "sparse" if whole_frame and device == "cpu" else "dense"
        self.emulator = deployment.emulator(device, mode)
        self.streams = not whole_frame

    def reset(self) -> None:
        if self.streams:  # Emulator.run starts every whole frame from a zero state itself
            self.emulator.reset_state()

    def step(self, payload: np.ndarray | None) -> Sequence:
        if not self.streams:
            raise UserError("this emulator backend runs whole frames only (run_frame)")
        graded = None if payload is None else self.deployment.quantise(payload)
        return self.emulator.step(graded)

    def run_frame(self, payloads: Sequence[np.ndarray | None], on_step=None,
                  layers=None) -> list[Sequence]:  # fmt: skip
        if self.streams:
            return super().run_frame(payloads, on_step)
        # Emulator.run predicts its memory (state and the read layers' spike records) and
        # refuses a frame that does not fit before it allocates anything
        trace = self.emulator.run(
            len(payloads),
            input_spikes=self.deployment.graded_payloads(payloads, np.int32),
            record=("s",),
            layers=layers,
        )
        out = [[None if layer.s is None else layer.s[..., t] for layer in trace.layers]
               for t in range(len(payloads))]  # fmt: skip
        if on_step is not None:
            for t, spikes in enumerate(out):
                on_step(t, spikes)
        return out


@register("torch")
class TorchFloatBackbone(Backbone):
    """The float SCNet of the source checkpoint, one ``SCNet.step`` per time step."""

    delay_per_layer = False

    def __init__(self, deployment: Deployment, device: str, checkpoint: str | None = None) -> None:
        super().__init__(deployment, device)
        import torch

        path = deployment.source_checkpoint(checkpoint)
        backbone = getattr(load_checkpoint(path).model, "backbone", None)
        if backbone is None or not hasattr(backbone, "step"):
            raise UserError(f"{path}: the checkpoint has no streaming (spiking) backbone")
        if len(backbone.blocks) != len(deployment.manifest.layers):
            raise UserError(
                f"the checkpoint's backbone has {len(backbone.blocks)} blocks, the deployment "
                f"{len(deployment.manifest.layers)} layers"
            )
        self.torch = torch
        self.backbone = backbone.to(device).eval()
        self.state = None

    def reset(self) -> None:
        self.state = None

    def step(self, payload: np.ndarray | None) -> Sequence:
        torch = self.torch
        x, y, c = self.deployment.input_shape
        if payload is None:
            inp = torch.zeros((1, c, x, y), device=self.device)
        else:
            inp = torch.as_tensor(np.asarray(payload, np.float32), device=self.device)
            inp = inp.permute(2, 0, 1).unsqueeze(0)  # (x, y, c) -> [1, C, X, Y]
        state = self.backbone.initial_state() if self.state is None else self.state
        spikes, new_state = [], []
        with torch.no_grad():
            for block, v in zip(self.backbone.blocks, state, strict=True):
                inp, v = block.step(inp, v)
                spikes.append(inp[0].permute(1, 2, 0))  # [C, X, Y] -> (x, y, c)
                new_state.append(v)
        self.state = new_state
        return spikes


@register("lava")
class LavaBackbone(Backbone):
    """Lava's CPU simulation of ``backbone.net`` (``snn_deploy.lava.run.run_netx``, which
    always stops the Lava runtime): one Lava run per frame, so it cannot stream step by step
    (``streams = False``)."""

    delay_per_layer = True
    streams = False

    def __init__(self, deployment: Deployment, device: str, **options) -> None:
        super().__init__(deployment, device, **options)
        require_lava("the lava backend")
        if device != "cpu":
            raise UserError("the lava backend is Lava's CPU simulation: use --device cpu")

    def reset(self) -> None:
        pass

    def step(self, payload: np.ndarray | None) -> Sequence:
        raise UserError("the lava backend runs whole frames only (run_frame)")

    def run_frame(self, payloads: Sequence[np.ndarray | None], on_step=None,
                  layers=None) -> list[Sequence]:  # fmt: skip
        graded = self.deployment.graded_payloads(payloads, np.int32)
        kwargs = self.deployment.netx_network_kwargs()
        run = run_netx(
            kwargs.pop("net_config"),
            num_steps=len(payloads),
            input_spikes=graded,
            record=("s",),
            **kwargs,
        )
        out = [[layer.s[..., t] for layer in run.trace.layers] for t in range(len(payloads))]
        if on_step is not None:
            for t, spikes in enumerate(out):
                on_step(t, spikes)
        return out
