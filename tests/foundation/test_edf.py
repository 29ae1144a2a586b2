"""Experiment files: read, validate, write; every error names file, line and expectation."""

from pathlib import Path

import numpy as np
import pytest

from gcs.experiment.edf import (
    EdfError,
    Experiment,
    Stage,
    example_names,
    example_path,
    format_edf,
    parse_edf,
    read_edf,
    stage_problems,
    write_edf,
)

CH2 = example_path("chapter2")


def test_chapter2_example_is_the_thesis_topology():
    exp = read_edf(CH2)
    assert exp.n == 5 and len(exp.stages) == 9
    s = exp.stage(1)
    # fig. 2.4/2.5: robots 2 and 3 hear robot 1, robot 4 hears 1 and 2; robot 1 leads.
    assert s.matrix.tolist() == [
        [0] * 5,
        [1, 0, 0, 0, 0],
        [1, 0, 0, 0, 0],
        [1, 1, 0, 0, 0],
        [0] * 5,
    ]
    assert s.leaders.tolist() == [3, 1, 1, 1, 0]


def test_every_example_loads():
    assert {"chapter2", "oscillator", "dynamic_formation", "dynamic_membership"} <= set(
        example_names()
    )
    for name in example_names():
        assert read_edf(example_path(name)).stages


def test_fewer_stages_repeat_the_last():
    text = "CM1\n0 1\n1 0\nLA1\n3 1\nDF1\n0 0 0 0\nCO1\n0 0 0 0 0 0\n"
    exp = parse_edf(text)
    assert len(exp.stages) == 1 and exp.stage(9) is exp.stage(1)


def test_write_then_read_is_identical(tmp_path: Path):
    exp = read_edf(example_path("dynamic_formation"))
    stages = list(exp.stages)
    stages[2] = Stage(
        stages[2].matrix,
        stages[2].leaders,
        (12.5, 7.25, 5, 3.5),
        (1.5, 0.0, 0.0, 0.1, 0.0044, 0.071),
    )
    exp = Experiment("x", stages)
    write_edf(exp, tmp_path / "x.edf")
    back = read_edf(tmp_path / "x.edf")
    assert back.stages == exp.stages


def test_classic_file_with_crlf_and_blank_lines_loads():
    text = CH2.read_text().replace("\n", "\r\n\r\n")
    assert parse_edf(text).stages == read_edf(CH2).stages


def _break(line_no: int, new: str) -> str:
    lines = CH2.read_text().splitlines()
    lines[line_no - 1] = new
    return "\n".join(lines) + "\n"


@pytest.mark.parametrize(
    ("text", "line", "words"),
    [
        (_break(3, "1 0 0 0"), 3, "expected 5 matrix entries"),
        (_break(4, "1 0 x 0 0"), 4, "found 'x'"),
        (_break(8, "3 1 1 17 0"), 8, "leader code"),
        (_break(3, "2 0 0 0 0"), 3, "matrix entry 0 or 1"),
        (_break(2, "1 0 0 0 0"), 2, "diagonal"),
        (_break(10, "0 0 0"), 10, "expected 4 values"),
        (_break(10, "0 0 1.5 0"), 10, "poe"),
        (_break(12, "0 0 0 nan 0 0"), 12, "finite"),
    ],
)
def test_bad_values_are_located(text, line, words):
    with pytest.raises(EdfError) as err:
        parse_edf(text, "bad.edf")
    assert err.value.line == line
    assert words in str(err.value) and str(err.value).startswith(f"bad.edf:{line}:")


def test_missing_section_is_named():
    text = "CM1\n0 1\n1 0\nLA1\n3 1\nCO1\n0 0 0 0 0 0\n"
    with pytest.raises(EdfError, match="no DF1 section"):
        parse_edf(text, "m.edf")


def test_wrong_size_in_a_later_stage():
    text = CH2.read_text().replace("CM2\n0 0 0 0 0\n", "CM2\n", 1)
    with pytest.raises(EdfError, match="CM2 has 4 rows; expected 5"):
        parse_edf(text, "s.edf")


def test_format_pads_to_nine_stages_like_the_2008_gui():
    exp = Experiment("one", [read_edf(CH2).stage(1)])
    assert format_edf(exp, pad=True).count("CM") == 9
    assert np.array_equal(parse_edf(format_edf(exp, pad=True)).stage(9).matrix, exp.stage(1).matrix)


# --- simulator settings (issue 12 item 7) -------------------------------------------------

SMALL = "CM1\n0 1\n1 0\nLA1\n3 1\nDF1\n0 0 0 0\nCO1\n0 0 0 0 0 0\n"


def test_a_classic_file_gets_the_default_simulator_settings():
    from gcs.experiment.settings import SimSettings

    exp = read_edf(CH2)
    assert exp.sim == SimSettings() and exp.sim.arena == (5.0, 5.0)
    assert exp.sim.obstacles == [] and not exp.sim.ghost and exp.sim.path is None
    assert "SIM" not in format_edf(exp)  # a classic file stays classic when written back


def test_the_sim_section_is_read_written_and_read_back(tmp_path):
    text = (
        SMALL + "SIM\narena 14 12.5\nobstacle 1 1 0 0\nobstacle -2 -2 -1 -1\nghost 1\npath line\n"
    )
    exp = parse_edf(text, "x.edf")
    assert exp.sim.arena == (14.0, 12.5) and exp.sim.ghost and exp.sim.path == "line"
    assert exp.sim.obstacles == [(0.0, 0.0, 1.0, 1.0), (-2.0, -2.0, -1.0, -1.0)]
    write_edf(exp, tmp_path / "x.edf")
    assert read_edf(tmp_path / "x.edf") == exp
    first = parse_edf("SIM\narena none\n" + SMALL, "y.edf")  # anywhere in the file
    assert first.sim.arena is None and first.stages == exp.stages


@pytest.mark.parametrize(
    ("sim", "line", "words"),
    [
        ("arena nan 5", 11, "an arena side"),
        ("arena 0.01 0.01", 11, "an arena side"),
        ("arena 5", 11, "arena W H"),
        ("obstacle 0 0 inf 1", 11, "corner"),
        ("obstacle 0 0 0 1", 11, "area"),
        ("ghost yes", 11, "ghost 0"),
        ("path spiral", 11, "path"),
        ("walls 5", 11, "SIM setting"),
    ],
)
def test_a_bad_sim_line_is_named(sim, line, words):
    with pytest.raises(EdfError) as err:
        parse_edf(SMALL + "SIM\n" + sim + "\n", "x.edf")
    assert err.value.line == line and words in err.value.message


def test_sim_appears_once():
    with pytest.raises(EdfError, match="SIM appears twice"):
        parse_edf(SMALL + "SIM\nghost 1\nSIM\nghost 0\n", "x.edf")


# --- files that are not experiment files (issue 16 item 12) --------------------------------


def _check(path):
    from tests.cli.conftest import gcs

    return gcs("edf", "check", str(path), timeout=20)


def test_a_fifo_is_refused_at_once(tmp_path):
    import os

    fifo = tmp_path / "pipe.edf"
    os.mkfifo(fifo)
    out = _check(fifo)  # today: waits for a writer for ever
    assert out.returncode == 2 and f"{fifo}: not a regular file" in out.stderr


def test_a_device_is_refused_at_once():
    out = _check("/dev/zero")  # today: reads until MemoryError
    assert out.returncode == 2 and "/dev/zero: not a regular file" in out.stderr


def test_a_file_over_the_size_limit_is_refused(tmp_path):
    from gcs.experiment.edf import MAX_BYTES

    big = tmp_path / "big.edf"
    with open(big, "wb") as f:
        f.truncate(MAX_BYTES + 1)
    out = _check(big)
    assert out.returncode == 2 and f"{big}: the file has {MAX_BYTES + 1} bytes" in out.stderr


def test_a_utf8_byte_order_mark_is_accepted(tmp_path):
    marked = tmp_path / "bom.edf"
    marked.write_bytes(b"\xef\xbb\xbf" + CH2.read_bytes())
    assert read_edf(marked).stages == read_edf(CH2).stages
    assert parse_edf("\ufeff" + SMALL).n == 2


@pytest.mark.parametrize("odd", ["\f", "\v", "\x1c", "\x85", "\u2028"])
def test_line_numbers_count_only_newlines(odd):
    text = SMALL.replace("0 1\n", f"0{odd}1\n").replace("3 1\n", "3 x\n")
    with pytest.raises(EdfError) as err:
        parse_edf(text, "x.edf")
    assert err.value.line == 5  # LA1's codes are on line 5 whatever else the file holds


def test_an_oscillator_gain_of_1e100_is_refused_before_a_run(tmp_path):
    from tests.cli.conftest import gcs

    bad = tmp_path / "fast.edf"
    bad.write_text(
        example_path("oscillator").read_text().replace("0.0044 0.0044", "1e100 1e100", 1)
    )
    out = _check(bad)
    assert out.returncode == 2 and "alphax" in out.stderr and f"{bad}:" in out.stderr
    out = gcs("run", str(bad), "--logs", str(tmp_path / "logs"))
    assert out.returncode == 2 and not (tmp_path / "logs").exists()


@pytest.mark.parametrize(
    ("la", "df", "co", "field"),
    [
        ("3 1 1 17 0", ["0", "0", "0", "0"], ["0"] * 6, "la"),
        ("3 1 1 1 0", ["0", "0", "1.5", "0"], ["0"] * 6, "df"),
        ("3 1 1 1 0", ["1e9", "0", "1", "0"], ["0"] * 6, "df"),
        ("3 1 1 1 0", ["0", "0", "0", "0"], ["0", "0", "0", "0", "1e100", "0"], "co"),
        ("3 1 1 1 0", ["0", "0", "0", "0"], ["0", "0", "0", "0", "nan", "0"], "co"),
    ],
)
def test_the_editor_and_the_reader_share_one_set_of_stage_rules(la, df, co, field):
    """What the reader refuses (with its line), the console's editor refuses (by field)."""
    from gcs.tui.screens.editor import check_stage

    matrix = read_edf(CH2).stage(1).matrix
    stage, errors = check_stage(matrix, la, df, co)
    assert stage is None and set(errors) == {field}
    stage, problems = stage_problems(matrix, la.split(), df, co)
    text = "\n".join(
        ["CM1", *(" ".join(map(str, row)) for row in matrix), "LA1", la, "DF1", " ".join(df)]
        + ["CO1", " ".join(co)]
    )
    with pytest.raises(EdfError) as err:
        parse_edf(text, "x.edf")
    assert err.value.message == problems[0].message == errors[field]
