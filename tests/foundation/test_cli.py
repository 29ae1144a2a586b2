"""The command line as a user types it."""

import subprocess
import sys

import pytest

from gcs.cli import COMMAND_MODULES, main


def gcs(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "gcs", *args], capture_output=True, text=True, timeout=120, cwd=cwd
    )


def test_run_prints_a_summary_and_the_run_folder_last(tmp_path):
    out = gcs("run", "chapter2", "--duration", "20", "--logs", str(tmp_path))
    assert out.returncode == 0, out.stderr
    lines = out.stdout.strip().splitlines()
    run_dir = tmp_path / lines[-1].split("/")[-1]
    assert lines[-1] == str(run_dir) and (run_dir / "robot1.txt").exists()
    assert "stages run: 2 of 9" in out.stdout and "simulated time: 20.0 s" in out.stdout
    assert "final formation error" in out.stdout
    assert (run_dir / "metadata.json").exists() and (run_dir / "experiment.edf").exists()


@pytest.mark.parametrize(
    ("edit", "line", "words"),
    [
        (lambda t: t.replace("1 0 0 0 0\n", "1 0 0 0\n", 1), 3, "expected 5 matrix entries"),
        (lambda t: t.replace("1 0 0 0 0\n", "1 0 a 0 0\n", 1), 3, "found 'a'"),
        (lambda t: t.replace("LA1\n", "", 1), None, "no LA1 section"),
        (lambda t: t.replace("3 1 1 1 0", "3 1 17 1 0", 1), 8, "leader code"),
    ],
)
def test_bad_experiment_gives_one_message_status_2_and_no_run_folder(tmp_path, edit, line, words):
    from gcs.experiment.edf import example_path

    bad = tmp_path / "bad.edf"
    bad.write_text(edit(example_path("chapter2").read_text()))
    logs = tmp_path / "logs"
    out = gcs("run", str(bad), "--logs", str(logs))
    assert out.returncode == 2
    message = out.stderr.strip().splitlines()
    assert len(message) == 1 and words in message[0] and str(bad) in message[0]
    if line:
        assert f"{bad}:{line}:" in message[0]
    assert not logs.exists()


def test_edf_check_prints_the_stages():
    out = gcs("edf", "check", "chapter2")
    assert out.returncode == 0
    assert (
        out.stdout.count("stage ") >= 9
        and "robot 4: code  1 (simple follower), hears 1, 2" in out.stdout
    )


def test_logs_export(tmp_path, chapter2_run):
    out = gcs("logs", "export", str(chapter2_run.run_dir), "--mat")
    assert out.returncode == 0 and out.stdout.strip().endswith(".mat")
    out = gcs("logs", "export", str(tmp_path / "nothing"), "--csv")
    assert out.returncode == 2 and "not a run folder" in out.stderr


def test_every_command_has_help(capsys):
    for name in COMMAND_MODULES:
        with pytest.raises(SystemExit) as exit_:
            main([name, "--help"])
        assert exit_.value.code == 0
        assert "usage: gcs " + name in capsys.readouterr().out


def test_bad_configuration_is_warned_before_the_run(tmp_path):
    from gcs.experiment.edf import example_path

    bad = tmp_path / "noleader.edf"
    bad.write_text(example_path("chapter2").read_text().replace("3 1 1 1 0", "1 1 1 1 0"))
    out = gcs("run", str(bad), "--duration", "1", "--logs", str(tmp_path / "logs"))
    assert out.returncode == 0
    assert out.stderr.startswith("warning: stages 1-9: no leader in this stage")
    assert out.stdout.index("experiment noleader") >= 0


def test_arena_and_ghost_options(tmp_path):
    out = gcs("run", "chapter2", "--arena", "3y", "--logs", str(tmp_path))
    assert out.returncode == 2 and "--arena: expected WxH" in out.stderr
    out = gcs(
        "run",
        "oscillator",
        "--ghost",
        "--arena",
        "none",
        "--duration",
        "360",
        "--logs",
        str(tmp_path),
    )
    assert out.returncode == 0, out.stderr
    error = float(out.stdout.split("final formation error: ")[1].split()[0])
    assert error < 0.05  # every hand point on the reference oscillator


def test_an_unreachable_robot_link_fails_plainly(tmp_path):
    import socket

    with socket.socket() as s:  # a port on loopback that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    out = gcs(
        "run",
        "chapter2",
        "--robot",
        f"1=tcp://127.0.0.1:{port}",
        "--duration",
        "2",
        "--logs",
        str(tmp_path / "logs"),
    )
    assert out.returncode == 1
    assert (
        out.stderr.strip()
        .splitlines()[-1]
        .startswith(f"gcs: error: robot 1 (tcp://127.0.0.1:{port})")
    )
    assert not (tmp_path / "logs").exists()


def test_sim_serves_until_terminated_and_reports_a_busy_port():
    import signal
    import socket

    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "sim", "--robots", "1", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("robot 1: tcp://127.0.0.1:")
        port = int(line.rsplit(":", 1)[1])
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass  # it listens on loopback
        busy = gcs("sim", "--robots", "1", "--port", str(port))
        assert busy.returncode == 1 and "gcs: error:" in busy.stderr
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 128 + signal.SIGTERM
    finally:
        proc.kill()
