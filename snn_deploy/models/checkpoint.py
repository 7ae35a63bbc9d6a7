"""SpikeCloudNet checkpoints: a plain dict of primitives and tensors, never pickled objects.

```
{
  "format": "snn-deploy.spikecloudnet",
  "format_version": 1,
  "recipe": {...},          # Recipe.to_dict(): encoding, model, train sections (primitives)
  "state_dict": {name: tensor},
  "metrics": {...},         # e.g. the val AP reached, epochs trained
  "versions": {...},        # snn_deploy, torch, numpy, python
  "train_state": {...},     # optional: optimizer state, epoch, step (for --resume)
}
```

It loads with ``torch.load(path, map_location="cpu", weights_only=True)``. The architecture
(SpikeCloudNet or its dense full-scan reference) is ``recipe["model"]["architecture"]``. The name
``default`` resolves to the checkpoint shipped in the package (``snn_deploy/assets/default.pt``).
"""

from __future__ import annotations

import io
import os
import platform
import sys
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import torch
from torch import nn

from snn_deploy import __version__
from snn_deploy.errors import UserError
from snn_deploy.fsutil import atomic_write, make_dirs
from snn_deploy.models.decode import DecodeConfig
from snn_deploy.models.dense_reference import DenseReference
from snn_deploy.models.spikecloudnet import SpikeCloudNet
from snn_deploy.recipe import Recipe, load_recipe, typed_recipe
from snn_deploy.wording import plural

FORMAT = "snn-deploy.spikecloudnet"
FORMAT_VERSION = 1
DEFAULT_NAME = "default"
#: Checkpoints shipped in the package, by name: what each was trained by is in docs/model.md.
PACKAGED = {
    DEFAULT_NAME: "default.pt",  # recipes/synthetic-tiny.yaml
    "edge": "edge.pt",  # recipes/edge.yaml, the paper's Table VII network
}
_REQUIRED_KEYS = ("format", "format_version", "recipe", "state_dict")


@dataclass
class LoadedCheckpoint:
    """A loaded, validated checkpoint: the model (eval mode, CPU), its recipe and metrics."""

    model: nn.Module
    recipe: Any  # snn_deploy.recipe.Recipe
    metrics: dict
    raw: dict = field(repr=False)
    path: Path | None = None


def packaged_checkpoint_path(name: str = DEFAULT_NAME) -> Path:
    """The packaged checkpoint ``name`` (a key of ``PACKAGED``)."""
    return Path(str(resources.files("snn_deploy") / "assets" / PACKAGED[name]))


def resolve_checkpoint_path(path_or_name: str | os.PathLike) -> Path:
    """A name of ``PACKAGED`` (``'default'``, ``'edge'``) -> the packaged checkpoint; anything
    else is a path that must exist."""
    if str(path_or_name) in PACKAGED:
        path = packaged_checkpoint_path(str(path_or_name))
        if not path.exists():
            raise UserError(f"the packaged {path_or_name} checkpoint is missing ({path})")
        return path
    path = Path(path_or_name)
    if not path.is_file():
        # a bare word (no directory, no suffix) was meant as a packaged name: list them
        plain = path.parent == Path(".") and not path.suffix
        names = ", ".join(f"'{n}'" for n in PACKAGED)
        also = f"; the packaged checkpoints are {names}" if plain else ""
        raise UserError(f"{path}: checkpoint file not found{also}")
    return path


def build_model(recipe: Recipe | str | os.PathLike) -> nn.Module:
    """A fresh (untrained) model of a ``Recipe`` (read once: ``load_recipe``, a checkpoint's or a
    deployment's), SpikeCloudNet or the dense reference as its ``model.architecture`` says.

    A recipe file's path (or a packaged recipe's name) is read here, once: the entry point of a
    user who holds a file, as ``save_checkpoint`` takes one. A dict is refused: whoever holds one
    validates it once with ``load_recipe``."""
    if isinstance(recipe, str | os.PathLike):
        return _build(load_recipe(recipe))
    return _build(typed_recipe(recipe, "build_model"))


def _build(recipe: Recipe) -> nn.Module:
    cls = SpikeCloudNet if recipe.model.architecture == "spikecloudnet" else DenseReference
    return cls(recipe.model, recipe.encoding.num_channels, DecodeConfig.from_recipe(recipe))


def library_versions() -> dict[str, str]:
    """Versions recorded in a checkpoint."""
    import numpy

    return {
        "snn_deploy": __version__,
        "torch": torch.__version__.split("+")[0],
        "numpy": numpy.__version__,
        "python": platform.python_version(),
    }


def _cpu_state_dict(model: nn.Module) -> dict[str, torch.Tensor]:
    # clone: a saved view would drag its whole storage into the file
    return {k: v.detach().cpu().clone().contiguous() for k, v in model.state_dict().items()}


def _canonical(obj: Any) -> Any:
    """A fresh copy with no shared containers and interned strings, so that pickle's memo (which
    depends on object identity, not value) writes equal payloads as equal bytes: an optimizer
    state restored by ``--resume`` shares tuples differently from one built in the run."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu().clone().contiguous()
    if isinstance(obj, dict):
        return {_canonical(k): _canonical(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_canonical(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(_canonical(v) for v in obj)
    if isinstance(obj, str):
        return sys.intern(obj)
    return obj


def save_checkpoint(
    path: str | os.PathLike,
    model: nn.Module,
    recipe: Any,
    metrics: dict | None = None,
    train_state: dict | None = None,
) -> Path:
    """Write a checkpoint atomically (``snn_deploy.fsutil.atomic_write``: the umask's mode).

    Serialised in memory first, so the bytes do not depend on the file name: the same model,
    recipe and metrics give a byte-identical file.
    """
    if isinstance(model, nn.parallel.DistributedDataParallel):
        model = model.module
    recipe_dict = load_recipe(recipe).to_dict()
    payload: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "recipe": recipe_dict,
        "state_dict": _cpu_state_dict(model),
        "metrics": dict(metrics or {}),
        "versions": library_versions(),
    }
    if train_state is not None:
        payload["train_state"] = train_state
    buf = io.BytesIO()
    torch.save(_canonical(payload), buf)
    path = Path(path)
    make_dirs(path.parent)
    atomic_write(path, buf.getvalue())
    return path


def read_raw_checkpoint(path_or_name: str | os.PathLike) -> tuple[Path, dict]:
    """The checkpoint dict, with its envelope (format, keys) checked; no model is built."""
    import pickle

    path = resolve_checkpoint_path(path_or_name)
    try:
        raw = torch.load(path, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as exc:
        detail = str(exc).split("WeightsUnpickler error:")[-1].strip()
        if detail.startswith(("Unsupported class", "Unsupported global")):
            reason = detail.splitlines()[0]
            raise UserError(
                f"{path}: refused to load: it holds pickled objects beyond tensors and "
                f"primitives ({reason})"
            ) from exc
        raise UserError(f"{path}: not a checkpoint (unreadable pickle data)") from exc
    except Exception as exc:  # any failure to parse a user's file means it is no checkpoint
        raise UserError(
            f"{path}: not a checkpoint (torch.load failed: {type(exc).__name__}: {exc})"
        ) from exc
    if not isinstance(raw, dict):
        raise UserError(f"{path}: not a checkpoint (holds a {type(raw).__name__}, not a dict)")
    if "format" not in raw:
        hint = (
            " (it looks like a bare state_dict)"
            if raw and all(isinstance(v, torch.Tensor) for v in raw.values())
            else ""
        )
        raise UserError(f"{path}: not an snn-deploy checkpoint: no 'format' key{hint}")
    if raw["format"] != FORMAT:
        raise UserError(f"{path}: checkpoint format {raw['format']!r}, expected {FORMAT!r}")
    if raw.get("format_version") != FORMAT_VERSION:
        raise UserError(
            f"{path}: checkpoint format_version {raw.get('format_version')!r}, this snn-deploy "
            f"reads version {FORMAT_VERSION}"
        )
    missing = [k for k in _REQUIRED_KEYS if k not in raw]
    if missing:
        raise UserError(f"{path}: checkpoint lacks {missing}")
    if not isinstance(raw["state_dict"], dict):
        raise UserError(f"{path}: checkpoint state_dict is not a dict")
    return path, raw


def load_checkpoint(
    path_or_name: str | os.PathLike, architecture: str | None = "spikecloudnet"
) -> LoadedCheckpoint:
    """Load and validate a checkpoint; the model comes back on the CPU in eval mode.

    ``architecture``: the model kind the caller needs (``spikecloudnet``, the deployable one,
    by default); None accepts the dense reference too. Raises ``UserError`` naming the problem:
    not a checkpoint, another architecture, invalid recipe, missing/unexpected/misshapen
    tensors, NaN or infinite weights.
    """
    path, raw = read_raw_checkpoint(path_or_name)
    try:
        recipe = load_recipe(raw["recipe"])
    except UserError as exc:
        raise UserError(f"{path}: checkpoint {exc}") from None
    arch = recipe.model.architecture
    if architecture is not None and arch != architecture:
        raise UserError(f"{path}: checkpoint holds a {arch!r} model, this needs {architecture!r}")
    state = raw["state_dict"]
    for name, tensor in state.items():
        if not isinstance(tensor, torch.Tensor):
            raise UserError(f"{path}: state_dict entry {name!r} is not a tensor")
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            bad = int((~torch.isfinite(tensor)).sum())
            raise UserError(f"{path}: weight {name!r} has {plural(bad, 'NaN/infinite value')}")
    model = _build(recipe)
    expected = model.state_dict()
    missing = sorted(set(expected) - set(state))
    unexpected = sorted(set(state) - set(expected))
    if missing or unexpected:
        raise UserError(
            f"{path}: weights do not fit the {arch} of its recipe: missing {_short(missing)}, "
            f"unexpected {_short(unexpected)}"
        )
    for name, tensor in expected.items():
        if tuple(state[name].shape) != tuple(tensor.shape):
            raise UserError(
                f"{path}: weight {name!r} has shape {tuple(state[name].shape)}, the recipe's "
                f"model needs {tuple(tensor.shape)}"
            )
    model.load_state_dict(state)
    model.eval()
    metrics = raw.get("metrics") or {}
    if not isinstance(metrics, dict):
        raise UserError(f"{path}: checkpoint metrics is a {type(metrics).__name__}, not a dict")
    return LoadedCheckpoint(model=model, recipe=recipe, metrics=dict(metrics), raw=raw, path=path)


def _short(names: list[str], limit: int = 4) -> str:
    if not names:
        return "none"
    more = f" (+{len(names) - limit} more)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more
