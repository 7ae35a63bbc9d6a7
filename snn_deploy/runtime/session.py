"""``open_deployment``: the one way to open a DEPLOY for work on the frames of a DATA tree.

``run``, ``energy DEPLOY``, ``eval DEPLOY`` and ``verify DEPLOY`` all start here: the validated
:class:`~snn_deploy.deploy.Deployment`, the dataset of the DATA tree, the encoding and the
decoder of the deployment's own recipe, the scanline period of the data's sensor, and the host
network (``host.onnx``, opened at first use) with the backbone backends.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cached_property

from snn_deploy.data.kitti import KittiDataset
from snn_deploy.deploy import Deployment, load_deployment
from snn_deploy.encoding.config import EncodingConfig
from snn_deploy.encoding.spikecloud import SpikeCloud, encode_points
from snn_deploy.errors import UserError
from snn_deploy.models.decode import DecodeConfig
from snn_deploy.runtime.backends import Backbone, get_backend
from snn_deploy.runtime.stream import HostNetwork
from snn_deploy.timeline import KITTI_SCAN_PERIOD_S
from snn_deploy.wording import plural


def scanline_period_s(sensor: dict | None, num_scanlines: int) -> tuple[float, str]:
    """The time between the schedule's scanlines, and where it came from.

    The schedule's scanlines are the encoding's elevation slices (or the sensor's lines in
    ``sensor`` mode); they divide the sensor's scan period (``sensor.json``, written by the
    simulator) or, for KITTI (no sensor file), the 10 Hz Velodyne's 100 ms (paper IV-C)."""
    if sensor and sensor.get("scan_period_s"):
        return float(sensor["scan_period_s"]) / num_scanlines, "sensor.json scan_period_s"
    return KITTI_SCAN_PERIOD_S / num_scanlines, "10 Hz scan (KITTI Velodyne, paper IV-C)"


def select_frames(ds, frames: int | None, exact: bool = False) -> list[str]:
    """The first ``frames`` frames of the split (all with None). ``exact``: the user asked for
    ``frames``, so a split with fewer is refused rather than run on what it has."""
    ids = list(ds.frame_ids)
    if not ids:
        raise UserError(f"{ds.root}: split '{ds.split}' has no frames")
    if frames is not None:
        if frames < 1:
            raise UserError(f"--frames must be >= 1, got {frames}")
        if exact and frames > len(ids):
            raise UserError(
                f"--frames {frames}: split '{ds.split}' of {ds.root} has "
                f"{plural(len(ids), 'frame')}; give --frames {len(ids)} or fewer, or leave "
                "--frames out for all"
            )
        ids = ids[:frames]
    return ids


@dataclass
class DeploymentSession:
    """A deployment opened for work (see :func:`open_deployment`)."""

    deployment: Deployment
    dataset: KittiDataset
    encoding: EncodingConfig
    decode: DecodeConfig
    device: str = "cpu"

    def frame_ids(self, frames: int | None, exact: bool = False) -> list[str]:
        """The first ``frames`` frames of the split (all with None); none is a UserError, and
        so is a split with fewer than ``frames`` where ``exact`` (:func:`select_frames`)."""
        return select_frames(self.dataset, frames, exact)

    @property
    def scanline_period(self) -> tuple[float, str]:
        """(seconds between scanlines, where that comes from) for this DATA tree's sensor."""
        return scanline_period_s(self.dataset.sensor, self.deployment.schedule.num_scanlines)

    def encode(self, frame) -> SpikeCloud:
        """A frame's points -> its SpikeCloud, with the deployment's encoding."""
        return encode_points(frame.points, self.encoding, frame.scanline)

    @cached_property
    def host(self) -> HostNetwork:
        """``host.onnx`` on onnxruntime (opened at first use)."""
        return HostNetwork(self.deployment.host, classes=self.decode.classes)

    def backend(self, name: str = "emulator", **options) -> Backbone:
        """The backbone backend ``name`` on this session's device."""
        return get_backend(name, self.deployment, self.device, **options)


def open_deployment(
    deploy_dir: str | os.PathLike,
    data: str | os.PathLike,
    split: str = "all",
    device: str = "cpu",
    score_threshold: float | None = None,
) -> DeploymentSession:
    """Load and check ``deploy_dir`` (``load_deployment``), open the ``split`` of the DATA tree
    ``data``, and take the encoding and the decoder from the deployment's recipe
    (``score_threshold`` replaces the decoder's ``head.score_threshold``). ``device`` is the
    torch device the CLI checked (``check_device``)."""
    deployment = load_deployment(deploy_dir)
    dataset = KittiDataset(data, split=split)
    recipe = deployment.recipe
    decode = DecodeConfig.from_recipe(recipe, score_threshold=score_threshold)
    return DeploymentSession(deployment, dataset, recipe.encoding, decode, device)
