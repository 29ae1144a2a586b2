"""`gcs edf`: check experiment files and list the shipped examples."""

from __future__ import annotations

import argparse

from controllers.base import CODE_NAMES
from gcs.commands.common import load_experiment
from gcs.experiment.edf import example_names, example_path
from gcs.experiment.topology import hears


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
    generate = sub.add_parser(
        "generate",
        help="write a sparse experiment file for a large team",
        description="Write an experiment file in the sparse form (docs/edf.md, 'Large "
        "teams'): nine stages of one generated topology, robot --leader a leader (code 3), "
        "the others code --code.",
    )
    generate.add_argument("--robots", type=int, required=True, metavar="N", help="team size")
    generate.add_argument(
        "--topology",
        required=True,
        metavar="RULE",
        help="ring, knn:K, disk:R (metres, at the initial placement) or grid",
    )
    generate.add_argument(
        "--leader", type=int, default=1, metavar="I", help="the leader's number (default 1)"
    )
    generate.add_argument(
        "--code", type=int, default=1, metavar="C", help="the others' code (default 1)"
    )
    generate.add_argument("--stages", type=int, default=9, metavar="S", help="stages (default 9)")
    generate.add_argument("--out", required=True, metavar="FILE", help="file to write")
    generate.set_defaults(func=generate_file)


def generate_file(args: argparse.Namespace) -> int:
    from gcs.cli import UsageError
    from gcs.experiment.edf import EdfError, parse_edf
    from gcs.experiment.topology import sparse_text

    try:
        text = sparse_text(args.robots, args.topology, args.leader, args.code, args.stages)
        parse_edf(text, args.out)  # the same checks as any file gets
    except (ValueError, EdfError) as exc:
        raise UsageError(str(exc)) from None
    try:
        with open(args.out, "w", encoding="ascii") as f:
            f.write(text)
    except OSError as exc:
        raise UsageError(f"--out {args.out}: cannot write ({exc.strerror})") from None
    print(f"{args.out}: {args.robots} robots, {args.stages} stages of {args.topology}")
    return 0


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
        for i in range(1, exp.n + 1):
            heard = [str(j + 1) for j in hears(stage.matrix, i - 1)]
            print(
                f"  robot {i}: code {stage.leaders[i - 1]:2d} "
                f"({CODE_NAMES[int(stage.leaders[i - 1])]}), hears "
                f"{', '.join(heard) if heard else 'nobody'}"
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
