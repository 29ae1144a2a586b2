"""`gcs edf`: check experiment files and list the shipped examples."""

from __future__ import annotations

import argparse

from controllers.base import CODE_NAMES
from gcs.commands.common import load_experiment
from gcs.experiment.edf import example_names, example_path


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "edf",
        help="check experiment files (.edf)",
        description="Check experiment files and list the examples.",
    )
    sub = p.add_subparsers(dest="edf_command", metavar="ACTION", required=True)
    check = sub.add_parser(
        "check",
        help="validate a file and print the stages it read",
        description="Validate an .edf file; print each stage it holds. "
        "Exit status 2 and one message naming the line on error.",
    )
    check.add_argument("file", metavar="FILE", help="an .edf file or a shipped example name")
    check.set_defaults(func=check_file)
    examples = sub.add_parser(
        "examples",
        help="list the shipped example experiments",
        description="List the example experiments shipped with gcs.",
    )
    examples.set_defaults(func=list_examples)


def check_file(args: argparse.Namespace) -> int:
    exp = load_experiment(args.file)
    print(
        f"{exp.source}: {len(exp.stages)} stage(s), {exp.n} robots"
        + (
            f"; stages {len(exp.stages) + 1}-9 repeat stage {len(exp.stages)}"
            if len(exp.stages) < 9
            else ""
        )
    )
    print(f"simulator: {describe_sim(exp.sim)}")
    for number, stage in enumerate(exp.stages, start=1):
        a, b, poe, shift = stage.df
        print(f"stage {number}:")
        for i, row in enumerate(stage.matrix, start=1):
            hears = [str(j) for j, v in enumerate(row, start=1) if v]
            print(
                f"  robot {i}: code {stage.leaders[i - 1]:2d} "
                f"({CODE_NAMES[int(stage.leaders[i - 1])]}), hears "
                f"{', '.join(hears) if hears else 'nobody'}"
            )
        print(f"  DF a {a:g} b {b:g} poe {poe} shift {shift:g} (tenths of a metre)")
        print(
            "  CO xinit {:g} yinit {:g} vxinit {:g} vyinit {:g} alphax {:g} alphay {:g}".format(
                *stage.co
            )
        )
    return 0


def describe_sim(sim) -> str:
    """The SIM settings in words, defaults included."""
    arena = "no walls" if sim.arena is None else f"arena {sim.arena[0]:g} x {sim.arena[1]:g} m"
    boxes = f"{len(sim.obstacles)} obstacle(s)" if sim.obstacles else "no obstacles"
    ghost = "ghost mode (robots pass through each other)" if sim.ghost else "robots collide"
    path = f"path {sim.path}" if sim.path else "the default path"
    return f"{arena}, {boxes}, {ghost}, {path}"


def list_examples(args: argparse.Namespace) -> int:
    for name in example_names():
        print(f"{name:20s} {example_path(name)}")
    return 0
