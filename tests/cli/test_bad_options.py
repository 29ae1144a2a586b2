"""Issue 12 item 13: every bad option value gets exit status 2 and one message, no traceback,
and `gcs run` makes no run folder for it."""

from __future__ import annotations

import pytest

from gcs.cli import main
from tests.cli.conftest import gcs, one_message


def call(capsys, *args: str) -> tuple[int, str]:
    """`gcs ARGS` in this process: (exit status, stderr)."""
    try:
        code = main(list(args))
    except SystemExit as exc:
        code = exc.code
    return int(code or 0), capsys.readouterr().err


RUN_CASES = [
    (["--robots", "9"], "no robot 9"),
    (["--robots", "0"], "--robots"),
    (["--robots", "6"], "no robot 6"),
    (["--robots", "0-2"], "--robots"),
    (["--robots", "1-1000"], "no robot 1000"),
    (["--robots", "1,,2"], "--robots"),
    (["--robots", "3-1"], "backwards"),
    (["--robot", "1=foo://x"], "foo://x"),
    (["--robot", "9=tcp://127.0.0.1:24001"], "--robot 9"),
    (["--robots", "1-2", "--robot", "3=tcp://127.0.0.1:24001"], "does not run"),
    (["--robot", "1=tcp://127.0.0.1:99999"], "--robot"),
    (["--robot", "x=tcp://127.0.0.1:24001"], "--robot"),
    (["--duration", "nan"], "--duration"),
    (["--duration", "inf"], "--duration"),
    (["--duration", "1e308"], "--duration"),
    (["--duration", "0"], "--duration"),
    (["--delay", "1e308"], "--delay"),
    (["--delay", "-0.1"], "--delay"),
    (["--loss", "1"], "--loss"),
    (["--obstacle", "nan,0,1,1"], "--obstacle"),
    (["--obstacle", "inf,0,1,1"], "--obstacle"),
    (["--obstacle", "0,0,0,1"], "no area"),
    (["--noise", "-1"], "--noise"),
    (["--noise", "nan"], "--noise"),
    (["--noise", "2"], "--noise"),
    (["--arena", "nanxnan"], "--arena"),
    (["--arena", "infxinf"], "--arena"),
    (["--arena", "0.01x0.01"], "--arena"),
    (["--seed", "-1"], "--seed"),
    (["--name", "x" * 300], "--name"),
]


@pytest.mark.parametrize(
    ("extra", "words"), RUN_CASES, ids=lambda v: " ".join(v) if isinstance(v, list) else None
)
def test_run_refuses_bad_values_with_one_message(capsys, tmp_path, extra, words):
    logs = tmp_path / "logs"
    message = one_message(
        call(capsys, "run", "chapter2", "--duration", "1", "--logs", str(logs), *extra)
    )
    assert words in message
    assert not logs.exists()


def test_a_bare_device_path_is_a_serial_link(capsys, tmp_path):
    """As in `gcs uav`: accepted as serial; the port does not exist, so the run fails (1)
    with one line naming it, not a complaint about the form."""
    code, err = call(capsys, "run", "chapter2", "--robot", "1=/dev/ttyS99", "--logs", str(tmp_path))
    assert code == 1 and "/dev/ttyS99" in err and "Traceback" not in err
    assert "expected N=URL" not in err


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["sim", "--robots", "-1"], "--robots"),
        (["sim", "--robots", "1", "--port", "70000"], "--port"),
        (["sim", "--robots", "2", "--port", "65535"], "--port"),
        (["sim", "--aircraft", "1", "--commbox-port", "0", "--loss", "nan"], "--loss"),
        (["sim", "--aircraft", "1", "--commbox-port", "0", "--delay", "1e308"], "--delay"),
        (["sim", "--aircraft", "1000", "--commbox-port", "0"], "--aircraft"),
        (["formation", "--a", "nan", "--b", "1", "--poe", "3", "--robots", "4"], "--a"),
        (["formation", "--a", "1", "--b", "1", "--poe", "3", "--robots", "1e9"], "--robots"),
        (["formation", "--a", "1", "--b", "1", "--poe", "0", "--robots", "4"], "--poe"),
        (["formation", "--a", "1", "--b", "1e308", "--poe", "3", "--robots", "4"], "--b"),
        (["logs", "list", "--logs", "/etc/passwd"], "not a folder"),
        (["logs", "export", "nothing", "--csv"], "not a run folder"),
        (["edf", "check", "/nonexistent.edf"], "cannot read"),
        (["tui", "--robot", "1=foo://x"], "foo://x"),
        (["tui", "--path", "spiral"], "--path"),
        (["tui", "--logs", "/etc/passwd"], "not a folder"),
    ],
)
def test_other_commands_refuse_bad_values_with_one_message(capsys, args, words):
    assert words in one_message(call(capsys, *args))


@pytest.mark.parametrize(
    "extra",
    [
        ["--robots", "9"],
        ["--robots", "1-100000000"],
        ["--duration", "nan"],
        ["--obstacle", "nan,0,1,1"],
    ],
)
def test_the_installed_command_refuses_at_once(tmp_path, extra):
    """The reported cases as a user types them: a traceback (exit 1), or no answer for 90 s."""
    out = gcs("run", "chapter2", "--logs", str(tmp_path / "logs"), *extra, timeout=30)
    one_message(out)
    assert not (tmp_path / "logs").exists()


def test_logs_folder_that_cannot_be_written(capsys, tmp_path):
    afile = tmp_path / "file"
    afile.write_text("x")
    assert "not a folder" in one_message(call(capsys, "run", "chapter2", "--logs", str(afile)))
    assert "longer than 255" in one_message(
        call(capsys, "run", "chapter2", "--logs", str(tmp_path / ("n" * 300)))
    )
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o555)
    # root writes anywhere but in a folder no one may write, such as /proc/1
    target = locked / "logs" if not _root() else "/proc/1/logs"
    assert "not writable" in one_message(call(capsys, "run", "chapter2", "--logs", str(target)))


def _root() -> bool:
    import os

    return os.geteuid() == 0
