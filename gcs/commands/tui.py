"""`gcs tui` (and `gcs` alone): the operator console."""

from __future__ import annotations

import argparse

from gcs.commands.common import logs_dir_text, robot_link_text
from gcs.experiment.paths import PATH_NAMES


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "tui",
        help="the operator console (the default command)",
        description="Open the operator console on the embedded simulator (four AmigoBots, two "
        "aircraft) with an example experiment loaded, or on the links given.",
    )
    p.add_argument(
        "--experiment",
        default="chapter2",
        metavar="EXPERIMENT.edf",
        help="experiment to load (file or example name; default chapter2)",
    )
    p.add_argument(
        "--path", choices=PATH_NAMES, default="circle", help="virtual-centre path (default circle)"
    )
    p.add_argument(
        "--robot",
        action="append",
        type=robot_link_text,
        metavar="N=URL",
        help="drive robot N over a link (tcp://, serial://); repeatable",
    )
    p.add_argument(
        "--uav-link",
        default="sim://",
        metavar="URL",
        help="CommBox link: sim:// (default), tcp://HOST:PORT, serial:///dev/ttyX",
    )
    p.add_argument(
        "--logs",
        type=logs_dir_text,
        default="logs",
        metavar="DIR",
        help="logs folder (default ./logs)",
    )
    p.add_argument(
        "--distributed",
        action="store_true",
        help="run experiments as agent processes over Zenoh, as gcs run --distributed does "
        "(default: in this process)",
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from gcs.tui.app import main as tui_main

    return tui_main(args)
