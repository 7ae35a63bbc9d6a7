"""Load and validate a DEPLOY directory written by ``snn-deploy compile``.

``load_deployment(path)`` checks that the manifest is there and is a deployment manifest of a
version this code reads, that every file it lists exists and that each file's sha256 matches the
manifest's ``hashes``; any failure is a ``UserError`` naming the file. The runtime, verify and
energy stages start here.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from snn_deploy.errors import UserError

MANIFEST = "manifest.json"
FORMAT = "snn-deploy.deployment"
FORMAT_VERSION = 1
REQUIRED_FILES = ("backbone.net", "host.onnx", "report.md")
REQUIRED_KEYS = (
    "target",
    "checkpoint",
    "recipe",
    "input_shape",
    "input_message_bits",
    "input_quantisation",
    "layers",
    "taps",
    "schedule",
    "host",
    "core_map",
    "hashes",
)


@dataclass(frozen=True)
class Deployment:
    """A validated DEPLOY directory."""

    path: Path
    manifest: dict

    @property
    def backbone(self) -> Path:
        return self.path / "backbone.net"

    @property
    def host(self) -> Path:
        return self.path / self.manifest["host"].get("file", "host.onnx")

    @property
    def nir(self) -> Path | None:
        p = self.path / "backbone.nir"
        return p if "backbone.nir" in self.manifest["hashes"] else None

    @property
    def input_shape(self) -> tuple[int, int, int]:
        return tuple(int(v) for v in self.manifest["input_shape"])

    @property
    def input_message_bits(self) -> int:
        return int(self.manifest["input_message_bits"])

    @property
    def schedule(self) -> dict:
        return self.manifest["schedule"]

    @property
    def taps(self) -> list[dict]:
        return self.manifest["taps"]

    def netx_network_kwargs(self, reset: bool = True) -> dict:
        """Keyword arguments for ``lava.lib.dl.netx.hdf5.Network`` that run this deployment."""
        kw = {
            "net_config": str(self.backbone),
            "input_shape": self.input_shape,
            "input_message_bits": self.input_message_bits,
        }
        if reset:
            kw["reset_interval"] = int(self.schedule["reset_interval"])
            kw["reset_offset"] = int(self.schedule["reset_offset"])
        return kw


def sha256_of(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def load_deployment(path: str | Path, check_hashes: bool = True) -> Deployment:
    """Validate and load the DEPLOY directory ``path`` (see the module docstring)."""
    root = Path(path)
    if not root.is_dir():
        raise UserError(f"{root}: not a deployment directory (run snn-deploy compile first)")
    mpath = root / MANIFEST
    if not mpath.is_file():
        raise UserError(f"{mpath}: missing; {root} is not a complete deployment")
    try:
        manifest = json.loads(mpath.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{mpath}: not valid JSON ({exc})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise UserError(f"{mpath}: not a snn-deploy deployment manifest (format != {FORMAT!r})")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise UserError(
            f"{mpath}: format_version {manifest.get('format_version')!r}, this snn-deploy reads "
            f"{FORMAT_VERSION}"
        )
    missing = [k for k in REQUIRED_KEYS if k not in manifest]
    if missing:
        raise UserError(f"{mpath}: missing field(s) {', '.join(missing)}")
    hashes = manifest["hashes"]
    for name in REQUIRED_FILES:
        if name not in hashes:
            raise UserError(f"{mpath}: hashes lists no {name}")
    for name, digest in hashes.items():
        fpath = root / name
        if not fpath.is_file():
            raise UserError(f"{fpath}: missing (listed in {MANIFEST})")
        if check_hashes and sha256_of(fpath) != digest:
            raise UserError(f"{fpath}: sha256 does not match {MANIFEST}; the file was changed")
    return Deployment(path=root, manifest=manifest)
