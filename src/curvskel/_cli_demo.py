"""``curvskel demo``: everything on built-in examples (a dented sheet, a sphere and a cube
pressing sequence), generated, analysed, scored and reported.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ._cli_analyze import _run_cloud
from ._cli_sequence import _run_sequence
from ._cli_simulate import _simulate

__all__ = ["demo_command"]


@click.command("demo")
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=Path("curvskel-demo"),
    show_default=True,
    help="Folder for the results.",
)
@click.option(
    "--frames",
    type=click.IntRange(4, 600),
    default=60,
    show_default=True,
    help="Frames per pressing sequence.",
)
@click.option(
    "--seed", type=int, default=0, show_default=True, help="Seed of the generated scenes."
)
def demo_command(out, frames, seed):
    """Run everything on built-in examples: a dented sheet, a sphere and a cube pressing sequence.

    Nothing to download: the scenes are generated, analysed, scored against
    their ground truth, and reported (report.html files, when the
    curvskel[report] extra is installed).
    """
    from .io.output import write_into
    from .sequence.evaluate import evaluate
    from .simulate import Bump, dented_sheet

    click.echo(
        "1/3  one scan: a 30 x 30 cm sheet, 2 mm spacing, 0.5 mm noise, a round dent 10 mm deep at "
        "(-7, 0) cm and a 3:1 elongated dent 8 mm deep at (7, 2) cm"
    )
    scene = dented_sheet(
        [
            Bump((-0.07, 0.0), -0.010, (0.015, 0.015)),
            Bump((0.07, 0.02), -0.008, (0.024, 0.008), angle=0.5),
        ],
        size=(0.3, 0.3),
        spacing=0.002,
        noise=0.0005,
        rng=seed,
    )
    _run_cloud(scene.cloud, out / "sheet", False, {}, False, with_report=True)
    for step, indenter in ((2, "sphere"), (3, "cube")):
        click.echo(
            f"\n{step}/3  {frames}-frame pressing sequence: a {indenter} pressed 8 mm into an elastic "
            "sheet (20 x 20 cm, 2 mm Poisson-disk sampling, 0.5 mm noise)"
        )
        scene_dir = _simulate(
            out / indenter / "scene", indenter, frames=frames, seed=seed, size=(0.2, 0.2)
        )
        result_dir = out / indenter / "result"
        from .io.frames import open_frames

        # the simulator's sheets face +z; written as PLY points, the files no longer say so
        _run_sequence(
            open_frames(scene_dir),
            result_dir,
            reference="first",
            with_report=True,
            options={"up": (0.0, 0.0, 1.0)},
        )
        ev = evaluate(result_dir, scene_dir)
        write_into(result_dir, "evaluation.json", json.dumps(ev.to_dict(), indent=1))
        sm = ev.summary
        click.echo(
            f"against the ground truth: mean IoU {sm['mean_iou']:.2f}, recall {sm['recall']:.2f}, "
            f"precision {sm['precision']:.2f}, depth error {sm['mean_depth_error']:.0%}, "
            f"onset frame {sm['detected_onset']} (true {sm['true_onset']})"
        )
    click.echo(f"\ndemo results in {out}/")
