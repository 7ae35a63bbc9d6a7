"""``snn-deploy simulate``: write a simulated MEMS-LiDAR dataset in the KITTI object layout."""

from __future__ import annotations

import click

from snn_deploy.cli.options import FRAMES, SEED, integer, number
from snn_deploy.data.simulator.scenes import SCENES
from snn_deploy.errors import UserError
from snn_deploy.wording import plural

ELEVATION = number(-90, 90, lo_open=True, hi_open=True)  # degrees


@click.command(short_help="Simulate a scanline LiDAR dataset as a KITTI tree.")
@click.option("-o", "--output", "output", required=True, type=click.Path(), help="Dataset root.")
@click.option("--frames", default=10, show_default=True, type=FRAMES, help="Frames to simulate.")
@click.option("--seed", default=0, show_default=True, type=SEED, help="Random seed.")
@click.option(
    "--scene",
    type=click.Choice(list(SCENES)),
    default="urban",
    show_default=True,
    help="urban: street with cars, pedestrians, cyclists; urban-near: the same street with"
    " every road user within 12.5 m (training data for recipes/edge.yaml); crowd: indoor"
    " conference hall.",
)
@click.option(
    "--force", is_flag=True, help="Replace OUTPUT if it holds an earlier simulated dataset."
)
@click.option(
    "--h-fov",
    type=number(0, 180, lo_open=True, hi_open=True),
    help="Horizontal field of view, degrees [90].",
)
@click.option(
    "--h-res", type=number(0, 180, lo_open=True), help="Horizontal resolution, degrees [0.2]."
)
@click.option(
    "--v-fov",
    type=(ELEVATION, ELEVATION),
    help="Elevation range LOW HIGH, degrees, each in (-90, 90) [-24 4].",
)
@click.option("--scanlines", type=integer(2, 200), help="Scanlines per scan [100].")
@click.option(
    "--h-rate", type=number(500, 2000), help="Horizontal scan rate, Hz (500-2000) [1000]."
)
@click.option("--v-rate", type=number(10, 30), help="Vertical scan rate, Hz (10-30) [10].")
@click.option(
    "--mount-height", type=number(0, 100, lo_open=True), help="Sensor height above ground, m [1.7]."
)
@click.option(
    "--vertical-mode",
    type=click.Choice(["non_resonant", "resonant"]),
    help="Vertical mirror: bottom-to-top sweep or resonant oscillation [non_resonant].",
)
def command(
    output, frames, seed, scene, force, h_fov, h_res, v_fov, scanlines, h_rate, v_rate,
    mount_height, vertical_mode,
) -> None:  # fmt: skip
    """Ray-cast a scanline (MEMS) LiDAR through random scenes and write OUTPUT as a KITTI tree:
    training/{velodyne,label_2,calib,scanline}, ImageSets/{train,val,trainval}.txt and
    sensor.json. The same seed gives byte-identical files."""
    import dataclasses
    from pathlib import Path

    from tqdm import tqdm

    # why: imported when the command runs, so that `--help` imports no numpy or torch
    from snn_deploy.data.simulator import ScannerConfig, simulate_dataset
    from snn_deploy.data.simulator.dataset import check_request, check_scanner

    check_request(Path(output), frames, scene, force, seed)

    overrides = {
        "h_fov_deg": h_fov,
        "h_res_deg": h_res,
        "v_fov_deg": tuple(v_fov) if v_fov else None,
        "num_scanlines": scanlines,
        "h_rate_hz": h_rate,
        "v_rate_hz": v_rate,
        "mount_height_m": mount_height,
        "vertical_mode": vertical_mode,
    }
    try:
        scanner = dataclasses.replace(
            ScannerConfig(), **{k: v for k, v in overrides.items() if v is not None}
        )
    except ValueError as exc:
        raise UserError(f"scanner option: {exc}") from exc
    check_scanner(scanner)
    with tqdm(
        total=frames, desc=f"simulate {scene}", unit="frame", file=click.get_text_stream("stderr")
    ) as bar:
        summary = simulate_dataset(
            output, frames, seed=seed, scene=scene, force=force, scanner=scanner,
            progress=lambda: bar.update(1),
        )  # fmt: skip
    objects = ", ".join(f"{n} {cls}" for cls, n in sorted(summary["objects"].items()))
    click.echo(
        f"wrote {plural(frames, f'{scene} frame')} to {output}: "
        f"{summary['points'] / frames:.0f} points/frame; labels: {objects or 'none'}"
    )
