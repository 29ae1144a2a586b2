"""Issue 12 item 13: any option values given to any command end with exit status 0, 1 or 2 and
no traceback. In-process `gcs.cli.main` calls (the entry point the installed script runs);
the servers of `gcs sim` and the console of `gcs tui` are replaced by stand-ins that return at
once, since only their option handling is under test here."""

from __future__ import annotations

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs.cli import main
from tests.cli.conftest import printed_options

NUMBERS = st.one_of(
    st.sampled_from(["nan", "inf", "-inf", "1e308", "-1", "0", "1e-300", "", "abc", "1,2", "0x10"]),
    st.integers(-(10**12), 10**12).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
)
SHORT = st.one_of(
    st.sampled_from(["nan", "inf", "-1", "0", "1e308", "x"]), st.floats(0.1, 2.0).map(str)
)
"""Durations: bad ones, or a valid one short enough for a test."""
ROBOTS = st.one_of(
    st.sampled_from(
        ["0", "6", "9", "0-2", "1-1000", "1-100000000", "1,,2", "3-1", "1-3", "2,4", ","]
    ),
    st.lists(st.integers(-2, 8), min_size=1, max_size=3).map(lambda v: ",".join(map(str, v))),
)
LINKS = st.sampled_from(
    [
        "1=foo://x",
        "1=/dev/ttyS99",
        "0=tcp://127.0.0.1:24002",
        "1=tcp://127.0.0.1:99999",
        "=",
        "1=",
        "1=tcp://",
        "1=serial://",
        "9=loop://",
        "x=tcp://127.0.0.1:1",
    ]
)
ARENAS = st.one_of(
    st.sampled_from(["none", "nanxnan", "infxinf", "0.01x0.01", "5x5", "x", "1x", "-5x5", "5x5x5"]),
    st.tuples(NUMBERS, NUMBERS).map("x".join),
)
BOXES = st.one_of(
    st.sampled_from(["nan,0,1,1", "inf,0,1,1", "0,0,0,1", "1,1,1", "0.5,0.5,1,1"]),
    st.lists(NUMBERS, min_size=4, max_size=4).map(",".join),
)


def status(capsys, args: list[str]) -> int:
    try:
        code = main(args)
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    assert code in (0, 1, 2), (args, code, err)
    return code


def options(pairs: dict[str, st.SearchStrategy]) -> st.SearchStrategy[list[str]]:
    """Some of the options, each with a drawn value, flattened to an argument list."""
    drawn = st.fixed_dictionaries({}, optional=pairs)
    return drawn.map(lambda d: [item for k, v in d.items() for item in (k, v)])


PROPERTY = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)


@PROPERTY
@given(
    extra=options(
        {
            "--robots": ROBOTS,
            "--robot": LINKS,
            "--delay": NUMBERS,
            "--loss": NUMBERS,
            "--noise": NUMBERS,
            "--arena": ARENAS,
            "--obstacle": BOXES,
            "--seed": NUMBERS,
            "--path": st.sampled_from(["line", "circle", "spiral"]),
        }
    ),
    duration=SHORT,
)
def test_run(capsys, tmp_path_factory, extra, duration):
    logs = tmp_path_factory.mktemp("logs")
    status(capsys, ["run", "chapter2", "--logs", str(logs), "--duration", duration, *extra])


@pytest.fixture
def servers_return_at_once(monkeypatch):
    import sim.arcos_endpoint
    import sim.uav.serve

    def serve(n, ready=None, stop=None, **kwargs):
        ready([f"stand-in {i}" for i in range(1, n + 1)])

    monkeypatch.setattr(sim.arcos_endpoint, "serve_robots", serve)
    monkeypatch.setattr(sim.uav.serve, "serve_aircraft", serve)


@PROPERTY
@given(
    extra=options(
        {
            "--robots": NUMBERS,
            "--port": NUMBERS,
            "--aircraft": NUMBERS,
            "--commbox-port": NUMBERS,
            "--loss": NUMBERS,
            "--duplicate": NUMBERS,
            "--corrupt": NUMBERS,
            "--delay": NUMBERS,
            "--seed": NUMBERS,
        }
    )
)
def test_sim(capsys, servers_return_at_once, extra):
    status(capsys, ["sim", *extra])


@PROPERTY
@given(
    extra=options(
        {
            "--a": NUMBERS,
            "--b": NUMBERS,
            "--poe": st.one_of(NUMBERS, st.integers(1, 40).map(str)),
            "--robots": st.one_of(NUMBERS, st.integers(1, 40).map(str)),
            "--shift": NUMBERS,
            "--width": NUMBERS,
        }
    )
)
def test_formation(capsys, extra):
    status(capsys, ["formation", "--no-plot", *extra])


@pytest.fixture
def console_returns_at_once(monkeypatch):
    import gcs.tui.app

    monkeypatch.setattr(gcs.tui.app, "main", lambda args: 0)


@PROPERTY
@given(
    extra=options(
        {
            "--robot": LINKS,
            "--path": st.sampled_from(["line", "spiral", ""]),
            "--logs": st.sampled_from(["/etc/passwd", "logs", "n" * 300, "/proc/1/x"]),
        }
    )
)
def test_tui(capsys, console_returns_at_once, extra):
    status(capsys, ["tui", *extra])


TOKENS = st.sampled_from(
    [
        "CM1",
        "LA1",
        "DF1",
        "CO1",
        "CM2",
        "SIM",
        "arena",
        "ghost",
        "obstacle",
        "path",
        "0",
        "1",
        "16",
        "17",
        "nan",
        "1e400",
        "1e100",
        "-3",
        "0.5",
        "\n",
        "\n",
        "\n",
        "\f",
        "\v",
        "\r\n",
        " ",
        "\ufeff",
        "\x00",
        "é",
    ]
)
CLASSIC = "CM1\n0 1\n1 0\nLA1\n3 1\nDF1\n0 0 0 0\nCO1\n0 0 0 0 0 0\n"


@PROPERTY
@given(noise=st.lists(TOKENS, max_size=40), at=st.integers(0, len(CLASSIC)))
def test_edf_check(capsys, tmp_path_factory, noise, at):
    path = tmp_path_factory.mktemp("edf") / "x.edf"
    path.write_text(CLASSIC[:at] + " ".join(noise) + CLASSIC[at:], encoding="utf-8")
    assert status(capsys, ["edf", "check", str(path)]) in (0, 2)


@PROPERTY
@given(
    run=st.sampled_from(["", ".", "..", "/", "/etc", "x" * 300, "nothing"]),
    fmt=st.sampled_from(["--mat", "--csv"]),
)
def test_logs(capsys, tmp_path_factory, run, fmt):
    logs = tmp_path_factory.mktemp("logs")
    status(capsys, ["logs", "list", "--logs", str(logs)])
    status(capsys, ["logs", "export", run, fmt, "--logs", str(logs)])


UAV_LINKS = st.sampled_from(
    [
        "sim://",
        "sim://?state=ready",
        "sim://?state=airborne",
        "sim://?state=bogus",
        "foo://x",
        "",
        "tcp://127.0.0.1:1",
        "tcp://127.0.0.1:99999",
        "/dev/ttyS99",
        "serial:///dev/null?baud=x",
    ]
)
UAV_FILES = st.sampled_from(["", "/dev/zero", "/nonexistent/wp.txt", "/etc", "/proc/1/wp.txt"])
UAV_LOGS = st.sampled_from(["/etc/passwd", "n" * 300, "/proc/1/x", "LOGS"])


def _uav_options(capsys, operation: str) -> dict[str, st.SearchStrategy]:
    """Every option of `gcs uav OPERATION`, read from its printed help, with a strategy of
    values: choices drawn from (and beside) its choices, durations short when valid, numbers
    else."""
    found: dict[str, st.SearchStrategy] = {}
    for flag, choices, _ in printed_options(capsys, "uav", operation):
        if flag == "--help":
            continue
        if choices:
            found[flag] = st.sampled_from([*choices, "x"])
        elif flag in ("--duration", "--seconds"):
            found[flag] = SHORT
        elif flag == "--logs":
            found[flag] = UAV_LOGS
        elif flag == "--leader-plan":
            found[flag] = UAV_FILES
        else:
            found[flag] = NUMBERS
    return found


UAV_OPERATIONS = (
    "zero-pressure", "check-sensors", "status", "failsafe", "home", "takeoff", "land", "loiter",
    "nav", "manual", "rc", "upload", "download", "follow", "telemetry",
)  # fmt: skip


@pytest.mark.parametrize("operation", UAV_OPERATIONS)
def test_uav(capsys, tmp_path_factory, operation):
    """Every `gcs uav` operation with random values for the station's options and its own."""
    positional = operation in ("upload", "download")

    @PROPERTY
    @given(
        common=options(
            {
                "--link": UAV_LINKS,
                "--addr": NUMBERS,
                "--timeout": NUMBERS,
                "--retries": NUMBERS,
                "--logs": UAV_LOGS,
            }
        ),
        extra=options(_uav_options(capsys, operation)),
        file=UAV_FILES,
    )
    def drive(common, extra, file):
        logs = str(tmp_path_factory.mktemp("logs"))
        common = [logs if v == "LOGS" else v for v in common]
        extra = [logs if v == "LOGS" else v for v in extra]
        files = [file or str(tmp_path_factory.mktemp("wp") / "wp.txt")] if positional else []
        # --logs first: a drawn --logs (later) wins, and nothing lands in the checkout's logs/
        status(capsys, ["uav", "--logs", logs, *common, operation, *extra, *files])

    drive()


@pytest.fixture
def agent_returns_at_once(monkeypatch):
    """`gcs agent`'s Zenoh node replaced: only its option handling and its link are tested."""
    import gcs.agents.agent

    class StandIn:
        late = 0

        def __init__(self, *args, **kwargs):
            pass

        def run_forever(self):
            return 0

        def close(self):
            pass

    monkeypatch.setattr(gcs.agents.agent, "Agent", StandIn)


@PROPERTY
@given(
    extra=options(
        {
            "--run": st.sampled_from(["r1", "", "a/b", "x" * 300, "*", "run-2"]),
            "--robot": st.one_of(NUMBERS, st.integers(0, 6).map(str)),
            "--link": st.one_of(LINKS.map(lambda s: s.split("=", 1)[1]), st.just("sim://")),
            "--zenoh": st.sampled_from(["tcp/127.0.0.1:1", "", "nonsense", "udp/[::1]:x"]),
        }
    )
)
def test_agent(capsys, agent_returns_at_once, extra):
    status(capsys, ["agent", *extra])
