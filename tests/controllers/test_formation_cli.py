"""`gcs formation`: slots per robot and a plot, metres on the command line."""

from __future__ import annotations

import pytest

from gcs.cli import main


def test_prints_slots_and_plot(capsys):
    assert main(["formation", "--a", "1", "--b", "1", "--poe", "3", "--robots", "4"]) == 0
    out = capsys.readouterr().out
    assert "1.0000      0.0000  ellipse" in out
    assert "0.2500      0.4330  chord" in out
    assert "+" in out and "4" in out.split("place")[-1]


def test_bad_values_exit_2(capsys):
    for args in (("--a", "-1", "--b", "1", "--poe", "3"), ("--a", "1", "--b", "1", "--poe", "0")):
        with pytest.raises(SystemExit) as exit_:
            main(["formation", *args, "--robots", "4"])
        assert exit_.value.code == 2
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and "gcs formation: error" in err
