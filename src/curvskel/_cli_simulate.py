"""``curvskel simulate``: a pressing sequence with its ground truth, and ``curvskel evaluate``:
a result folder scored against it.

Click only; :mod:`curvskel.simulate` and :mod:`curvskel.sequence.evaluate` are imported when a
command runs.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from ._cli_options import _fail

__all__ = ["simulate_command", "evaluate_command", "_simulate"]

_INDENTERS = ("sphere", "cube", "punch", "finger", "fingers")


def _indenters(name: str, fingers: int):
    from .simulate import Cube, Fingertip, FlatPunch, Sphere, hand_grasp

    return {
        "sphere": lambda: [Sphere(0.02)],
        "cube": lambda: [Cube(0.03)],
        "punch": lambda: [FlatPunch(0.012)],
        "finger": lambda: [Fingertip(0.008, 0.04)],
        "fingers": lambda: list(hand_grasp(fingers)),
    }[name]()


@click.command("simulate")
@click.option(
    "--indenter",
    type=click.Choice(_INDENTERS),
    default="sphere",
    show_default=True,
    help="What presses the sheet (punch = cylinder / flat punch; fingers = a hand grasp).",
)
@click.option(
    "--fingers", type=click.IntRange(2, 5), default=3, show_default=True, help="Fingers of a grasp."
)
@click.option("--frames", type=click.IntRange(4, 10_000), default=60, show_default=True)
@click.option(
    "--depth", type=float, default=0.008, show_default=True, help="Deepest indentation, metres."
)
@click.option(
    "--sampling",
    type=click.Choice(["poisson", "uniform", "camera"]),
    default="poisson",
    show_default=True,
    help="CAD-like unstructured cloud, or an organized depth-camera view.",
)
@click.option(
    "--noise", type=float, default=None, help="Point noise sigma, metres (camera: depth-dependent)."
)
@click.option(
    "--mechanics", type=click.Choice(["elastic", "profile"]), default="elastic", show_default=True
)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--out", type=click.Path(path_type=Path), required=True, help="Folder for the frames and truth."
)
def simulate_command(indenter, fingers, frames, depth, sampling, noise, mechanics, seed, out):
    """Generate a pressing sequence with ground truth (approach, press, hold, release)."""
    path = _simulate(
        out,
        indenter,
        fingers=fingers,
        frames=frames,
        depth=depth,
        sampling=sampling,
        noise=noise,
        mechanics=mechanics,
        seed=seed,
    )
    click.echo(f"wrote {frames} frames and their ground truth into {path}")


def _simulate(
    out,
    indenter,
    *,
    fingers=3,
    frames=60,
    depth=0.008,
    sampling="poisson",
    noise=None,
    mechanics="elastic",
    seed=0,
    size=(0.3, 0.3),
):
    from .simulate import Sheet, Trajectory, simulate_sequence, write_sequence

    press = max(1, round(frames / 3))
    approach = max(1, round(frames / 6))
    hold = max(1, round(frames / 4))
    release = frames - approach - press - hold
    if release < 1:
        _fail(
            f"--frames {frames} is too short for approach, press, hold and release; use at least 4"
        )
    traj = Trajectory(
        n_frames=frames, approach=approach, press=press, hold=hold, release=release, max_depth=depth
    )
    seq = simulate_sequence(
        _indenters(indenter, fingers),
        traj,
        sheet=Sheet(size=size),
        sampling=sampling,
        noise=noise,
        mechanics=mechanics,
        rng=seed,
    )
    return write_sequence(seq, out)


@click.command("evaluate")
@click.argument("result", type=click.Path(path_type=Path))
@click.argument("truth", type=click.Path(path_type=Path))
@click.option(
    "--out", type=click.Path(path_type=Path), default=None, help="Write evaluation.json here."
)
@click.option("--json", "as_json", is_flag=True, help="Print the evaluation as JSON on stdout.")
def evaluate_command(result, truth, out, as_json):
    """Score a result folder against a simulated ground truth folder."""
    from .io.output import write_into
    from .sequence.evaluate import evaluate as run_evaluation

    ev = run_evaluation(result, truth)
    doc = json.dumps(ev.to_dict(), indent=1)
    if out is not None:
        write_into(out, "evaluation.json", doc)
    if as_json:
        click.echo(doc)
        return
    s = ev.summary

    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    click.echo(
        f"{s['n_frames']} frames, {s['n_true']} true and {s['n_detected']} detected deformations"
    )
    click.echo(
        f"mean IoU {fmt(s['mean_iou'], '.3f')}, recall {fmt(s['recall'], '.3f')}, "
        f"precision {fmt(s['precision'], '.3f')}"
    )
    click.echo(
        f"centre error {fmt(s['mean_center_error'], '.4g')}, depth error {fmt(s['mean_depth_error'], '.1%')}, "
        f"area error {fmt(s['mean_area_error'], '.1%')}, volume error {fmt(s['mean_volume_error'], '.1%')}"
    )
    click.echo(
        f"onset: true {s['true_onset']}, detected {s['detected_onset']}, error {s['onset_error']}"
    )
