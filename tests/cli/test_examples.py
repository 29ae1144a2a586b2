"""Issue 12 item 7: every shipped example, run with no flags, ends within 5 cm of its slots
or reference (read from its logs), because the example carries the simulator settings it
needs; and `gcs run` warns before it starts when those settings are overridden badly."""

from __future__ import annotations

import numpy as np
import pytest

from gcs.cli import main
from gcs.experiment.edf import example_names, read_edf
from gcs.logbook import read_log
from gcs.runner.runner import true_slots
from tests.cli.conftest import call

TOLERANCE = 0.05  # m


def end_errors(run_dir) -> dict[int, float]:
    """Distance (m) of each robot still in the team at the end from its slot about the
    planner's virtual centre (or from its reference, for the oscillators)."""
    experiment = read_edf(run_dir / "experiment.edf")
    planner = read_log(run_dir / "planner.txt")
    vc = np.array([planner[k][-1] for k in ("vc_x", "vc_y", "vc_theta")])
    stage = experiment.stage(int(planner["stage"][-1]))
    errors = {}
    for path in sorted(run_dir.glob("robot*.txt")):
        number = int(path.stem.removeprefix("robot"))
        i = number - 1
        linked = stage.matrix[i].any() or stage.matrix[:, i].any()
        if not stage.leaders[i] or not linked:  # not in the team at the end (it left)
            continue
        log = read_log(path)
        hand = np.array([log["hx"][-1], log["hy"][-1]])
        target = np.array([[log["tx"][-1], log["ty"][-1]]])
        estimate = np.array([[log[k][-1] for k in ("vc_x", "vc_y", "vc_theta")]])
        errors[number] = float(np.linalg.norm(hand - true_slots(target, estimate, vc)[0]))
    return errors


def run(capsys, *args: str) -> tuple[int, str, str]:
    code = main(list(args))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("name", example_names())
def test_example_ends_within_5_cm_with_no_flags(capsys, tmp_path, name):
    code, out, err = run(capsys, "run", name, "--logs", str(tmp_path))
    assert code == 0, err
    assert "warning" not in err, err
    run_dir = tmp_path / out.strip().splitlines()[-1].split("/")[-1]
    errors = end_errors(run_dir)
    assert len(errors) >= 3 and max(errors.values()) < TOLERANCE, errors


def test_a_formation_too_large_for_the_walls_is_warned(capsys, tmp_path):
    code, _, err = run(
        capsys,
        "run",
        "dynamic_formation",
        "--arena",
        "5x5",
        "--path",
        "circle",
        "--duration",
        "0.1",
        "--logs",
        str(tmp_path),
    )
    assert code == 0
    assert "warning: stages 3, 4, 5, 6, 7, 8, 9: the formation" in err and "5 m x 5 m" in err


def test_oscillators_that_collide_on_one_point_are_warned(capsys, tmp_path):
    code, _, err = run(
        capsys, "run", "oscillator", "--no-ghost", "--duration", "0.1", "--logs", str(tmp_path)
    )
    assert code == 0 and "coupled oscillators (codes 15-16) all track one reference" in err


def test_flags_override_the_files_settings(capsys, tmp_path):
    """`--arena none` takes the walls away from an example that has them, and the warning of
    a formation too large for the walls goes with them."""
    common = ("dynamic_formation", "--path", "circle", "--duration", "0.1", "--logs", str(tmp_path))
    code, out, err = run(capsys, "run", *common, "--arena", "none")
    assert code == 0 and "path circle" in out and "warning" not in err
    _, _, err = run(capsys, "run", *common)
    assert "warning" not in err  # the file's 14 m x 14 m arena holds it on the circle
    _, _, err = run(capsys, "run", *common, "--arena", "5x5")
    assert "past its 5 m x 5 m walls" in err


def test_a_robot_that_left_the_team_counts_in_no_summary_error(tmp_path, capsys):
    """dynamic_membership ends with robot 3 out of the team (fig. 3.8): the summary's
    formation and estimate errors are those of the robots still in it."""
    code, out, _ = call(capsys, "run", "dynamic_membership", "--logs", str(tmp_path))
    assert code == 0
    line = next(text for text in out.splitlines() if text.startswith("final formation error"))
    errors = [float(word) for word in line.replace("m", " ").split() if word[0].isdigit()]
    assert max(errors) < 0.05, line
