"""The frame budget: the finest decimation whose frames fit the time budget (sequence/_budget.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from curvskel.cli import main
from curvskel.sequence import analyze_sequence
from curvskel.sequence._budget import BUDGET_STEPS, BUDGET_TRIAL_FRAMES, choose_decimation
from curvskel.simulate import Camera, Sphere, Trajectory, dented_sheet, simulate_sequence


def _model(ms_full):
    """Frame time proportional to the pixels kept: ms_full / step^2 (and the steps asked for)."""
    asked = []

    def run_trial(step):
        asked.append(step)
        return [ms_full / step**2 / 1e3] * BUDGET_TRIAL_FRAMES

    return run_trial, asked


@pytest.mark.parametrize(
    ("budget", "step"), [(150, 1), (40, 2), (20, 3), (10, 4), (5, 6), (2.5, 8)]
)
def test_the_finest_step_within_the_budget_is_chosen(budget, step):
    run_trial, asked = _model(150.0)
    chosen, record = choose_decimation(budget, run_trial)
    assert chosen == step
    # Finest first, stopping at the first that fits
    assert asked == [s for s in BUDGET_STEPS if s <= step]
    assert record["met"] and record["decimate"] == step and record["budget_ms"] == budget
    assert record["median_ms"][str(step)] == pytest.approx(150.0 / step**2, abs=0.01)


def test_a_budget_nothing_meets_takes_the_coarsest_step_and_says_so():
    run_trial, asked = _model(1500.0)
    with pytest.warns(UserWarning, match=r"frame budget of 1 ms is not met: frames decimated by 8"):
        chosen, record = choose_decimation(1, run_trial)
    assert chosen == BUDGET_STEPS[-1] and asked == list(BUDGET_STEPS) and not record["met"]


@pytest.mark.parametrize("bad", [0, -5, float("nan"), float("inf"), "fast"])
def test_absurd_budgets_are_refused(bad):
    with pytest.raises(ValueError, match="budget_ms"):
        choose_decimation(bad, _model(1.0)[0])


@pytest.fixture(scope="module")
def camera_frames():
    traj = Trajectory(n_frames=6, approach=1, press=2, hold=2, release=1, max_depth=0.006)
    sim = simulate_sequence(
        Sphere(0.03),
        traj,
        sampling="camera",
        camera=Camera(width=96, height=72, fx=110.0, depth_noise=1.5e-3),
        rng=0,
    )
    return [f.cloud for f in sim.frames]


def test_analyze_sequence_with_a_budget_records_the_trial_and_runs_at_its_step(camera_frames):
    roomy = analyze_sequence(camera_frames, budget_ms=1e6, reference="first")
    assert roomy.parameters["decimate"] == 1 and roomy.parameters["budget"]["met"]
    assert list(roomy.parameters["budget"]["median_ms"]) == ["1"]
    with pytest.warns(UserWarning, match="not met"):
        tight = analyze_sequence(
            camera_frames, budget_ms=1e-6, reference="first", keep_analyses=True
        )
    assert tight.parameters["decimate"] == BUDGET_STEPS[-1]
    assert list(tight.parameters["budget"]["median_ms"]) == [str(s) for s in BUDGET_STEPS]
    h, w = camera_frames[0].shape
    step = BUDGET_STEPS[-1]
    assert tight.analyses[0].cloud.shape == (-(-h // step), -(-w // step))
    # the same as asking for that decimation directly
    direct = analyze_sequence(camera_frames, decimate=step, reference="first")
    assert [f.n_deformations for f in tight.frames] == [f.n_deformations for f in direct.frames]


def test_budget_needs_organized_frames_and_excludes_decimate(camera_frames):
    sheets = [dented_sheet(size=(0.08, 0.08), rng=i).cloud for i in range(2)]
    with pytest.raises(ValueError, match="needs organized frames"):
        analyze_sequence(sheets, budget_ms=30)
    with pytest.raises(ValueError, match="not both"):
        analyze_sequence(camera_frames, budget_ms=30, decimate=2)


def test_cli_budget_refusals(tmp_path, capsys):
    np.save(tmp_path / "f0.npy", dented_sheet(size=(0.08, 0.08), rng=1).cloud.points)
    assert (
        main(
            [
                "sequence",
                str(tmp_path / "*.npy"),
                "--out",
                str(tmp_path / "o"),
                "--budget-ms",
                "30",
                "--decimate",
                "2",
            ]
        )
        == 2
    )
    assert (
        "give --budget-ms (the decimation is then chosen) or --decimate, not both"
        in capsys.readouterr().err
    )
    assert (
        main(
            [
                "sequence",
                str(tmp_path / "*.npy"),
                "--out",
                str(tmp_path / "o"),
                "--budget-ms",
                "30",
                "--resume",
            ]
        )
        == 2
    )
    assert "--budget-ms cannot resume a run" in capsys.readouterr().err


def test_cli_budget_with_a_reference_frame(camera_frames, tmp_path, capsys):
    """The command line end to end: --budget-ms beside --reference first / an index."""
    for i, c in enumerate(camera_frames):
        np.save(tmp_path / f"f{i}.npy", c.points.reshape(*c.shape, 3))
    frames = str(tmp_path / "f*.npy")
    assert (
        main(
            [
                "sequence",
                frames,
                "--reference",
                "first",
                "--window",
                "auto",
                "--budget-ms",
                "1e6",
                "--out",
                str(tmp_path / "roomy"),
            ]
        )
        == 0
    )
    assert "frame budget 1e+06 ms: decimation 1" in capsys.readouterr().out
    doc = json.loads((tmp_path / "roomy" / "sequence.json").read_text())
    assert doc["parameters"]["budget"]["decimate"] == doc["parameters"]["decimate"] == 1
    assert doc["parameters"]["reference"] == "first"
    assert (
        main(
            ["sequence", frames, "--reference", "2", "--out", str(tmp_path / "indexed"), "--quiet"]
        )
        == 0
    )
    doc = json.loads((tmp_path / "indexed" / "sequence.json").read_text())
    assert doc["parameters"]["reference"] == 2 and "budget" not in doc["parameters"]
