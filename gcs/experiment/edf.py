"""Experiment files (.edf), the format of thesis table 2.1.

A file holds up to nine stages; each stage has four sections:

    CM#   N lines of N entries: the communication matrix (a_ij = 1: robot i receives from j)
    LA#   one line of N leader-array codes (table B.1, 0-16)
    DF#   a b poe shift   (a, b and shift in tenths of a metre; poe a whole number)
    CO#   xinit yinit vxinit vyinit alphax alphay   (m, m, m/s, m/s, 1/s^2)

Tokens are whitespace-separated; blank lines are ignored. A file with fewer than nine stages
repeats its last stage. One optional `SIM` section (not numbered) holds the simulator settings
the experiment needs (gcs/experiment/settings.py). Every error names the file, the line and
what was expected.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp

from gcs.experiment import topology
from gcs.experiment.settings import SettingError, SimSettings, apply_line, format_lines
from gcs.inputfile import InputFileError, read_input_file

MAX_STAGES = 9
STAGE_SECONDS = 10.0
"""Length of a stage (s): the thesis switches stages every 10 s."""
MAX_CODE = 16
DF_CODES = frozenset({12, 13, 14})
SECTIONS = ("CM", "LA", "DF", "CO")
_HEADER = re.compile(r"^(CM|LA|DF|CO)(\d+)$", re.IGNORECASE)
SIM_HEADER = "SIM"
MAX_BYTES = 16 * 1024 * 1024
"""Largest experiment file read (16 MiB): a dense nine-stage file of about 480 robots; larger
teams use the sparse form."""
MAX_ALPHA = 100.0
"""Largest |alphax|, |alphay| (1/s^2): an oscillation period of at least 0.63 s, six ticks."""
MAX_LENGTH = 1e5
"""Largest |a|, |b|, |shift| (tenths of a metre, 10 km) and |xinit|, |yinit| (m) and speed
(m/s) of a stage."""


class EdfError(ValueError):
    """A malformed experiment file, located by file and line."""

    def __init__(self, source: str, line: int | None, message: str):
        self.source, self.line, self.message = source, line, message
        where = f"{source}:{line}" if line else source
        super().__init__(f"{where}: {message}")


@dataclass(frozen=True)
class Stage:
    """One stage's parameters, exactly as the file holds them (file units)."""

    matrix: np.ndarray
    leaders: np.ndarray
    df: tuple[float, float, int, float]
    co: tuple[float, float, float, float, float, float]

    @property
    def n(self) -> int:
        return len(self.leaders)

    @property
    def shape_m(self) -> tuple[float, float, int, float]:
        """Dynamic-formation parameters in metres: a, b, poe, shift."""
        a, b, poe, shift = self.df
        return a / 10.0, b / 10.0, poe, shift / 10.0

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Stage):
            return NotImplemented
        return (
            topology.same_matrix(self.matrix, other.matrix)
            and np.array_equal(self.leaders, other.leaders)
            and self.df == other.df
            and self.co == other.co
        )

    __hash__ = None  # type: ignore[assignment]


@dataclass
class Experiment:
    """A named sequence of one to nine stages, and the simulator settings it needs."""

    name: str
    stages: list[Stage]
    source: str = field(default="<memory>", compare=False)
    sim: SimSettings = field(default_factory=SimSettings)

    @property
    def n(self) -> int:
        return self.stages[0].n

    def stage(self, number: int) -> Stage:
        """Stage `number` (1-based); beyond the last stored stage, the last one."""
        if not 1 <= number <= MAX_STAGES:
            raise ValueError(f"stage numbers run from 1 to {MAX_STAGES}, not {number}")
        return self.stages[min(number, len(self.stages)) - 1]


@dataclass
class _Line:
    number: int
    tokens: list[str]


def _lines(text: str) -> Iterator[_Line]:
    """Non-blank lines, numbered as editors do: only "\\n" ends a line (a form feed or a
    vertical tab is whitespace inside one)."""
    for number, raw in enumerate(text.split("\n"), start=1):
        tokens = raw.replace("\x00", " ").split()
        if tokens:
            yield _Line(number, tokens)


class _Bad(ValueError):
    """A token or value that breaks a rule (the message, without file and line)."""


def _parse_number(token: str, what: str) -> float:
    try:
        value = float(token)
    except ValueError:
        raise _Bad(f"expected {what}, found {token!r}") from None
    if not math.isfinite(value):
        raise _Bad(f"expected a finite number for {what}, found {token!r}")
    return value


def _parse_whole(token: str, what: str, lo: int, hi: int | None) -> int:
    value = _parse_number(token, what)
    if value != int(value) or value < lo or (hi is not None and value > hi):
        bound = f"{lo}-{hi}" if hi is not None else f">= {lo}"
        raise _Bad(f"expected {what} (a whole number {bound}), found {token!r}")
    return int(value)


def _whole(token: str, src: str, line: int, what: str, lo: int, hi: int | None) -> int:
    try:
        return _parse_whole(token, what, lo, hi)
    except _Bad as exc:
        raise EdfError(src, line, str(exc)) from None


class StageProblem(NamedTuple):
    """A stage value that breaks a rule: `field` is 'cm', 'la', 'df' or 'co'; `row` is the
    matrix row (0-based) of a 'cm' problem."""

    field: str
    message: str
    row: int | None = None


def stage_problems(
    matrix, leader_tokens: list[str], df_tokens: list[str], co_tokens: list[str]
) -> tuple[Stage | None, list[StageProblem]]:
    """The rules of one stage's values, shared by the file reader and the console's editor:
    (the stage, []) or (None, the first problem of each field, in file order)."""
    problems: list[StageProblem] = []
    n = matrix.shape[0]
    bad = _matrix_problem(matrix)
    if bad is not None:
        problems.append(bad)
    leaders: list[int] = []
    if len(leader_tokens) != n:
        problems.append(
            StageProblem("la", f"expected {n} leader-array codes, found {len(leader_tokens)}")
        )
    else:
        try:
            leaders = [_parse_whole(t, "a leader code", 0, MAX_CODE) for t in leader_tokens]
        except _Bad as exc:
            problems.append(StageProblem("la", str(exc)))
    df = co = None
    try:
        df = _df_values(df_tokens, set(leaders))
    except _Bad as exc:
        problems.append(StageProblem("df", str(exc)))
    try:
        co = _co_values(co_tokens)
    except _Bad as exc:
        problems.append(StageProblem("co", str(exc)))
    if problems:
        return None, problems
    return Stage(matrix, np.array(leaders, dtype=int), df, co), []


def _matrix_problem(matrix) -> StageProblem | None:
    """Entries 0 or 1, none on the diagonal (a robot does not receive from itself)."""
    if sp.issparse(matrix):
        coo = sp.coo_array(matrix)
        rows, cols, values = coo.row, coo.col, coo.data
    else:
        rows, cols = np.nonzero(np.asarray(matrix))
        values = np.asarray(matrix)[rows, cols]
    wrong = np.flatnonzero(values != 1)
    if wrong.size:
        k = wrong[np.argmin(rows[wrong])]
        r, c, v = int(rows[k]), int(cols[k]), float(values[k])
        return StageProblem(
            "cm", f"row {r + 1}, column {c + 1}: expected a matrix entry 0 or 1, found {v:g}", r
        )
    diagonal = np.flatnonzero(rows == cols)
    if diagonal.size:
        r = int(rows[diagonal].min())
        return StageProblem(
            "cm",
            f"expected 0 on the diagonal (a robot does not receive from itself), found 1 in "
            f"row {r + 1}",
            r,
        )
    return None


def _df_values(tokens: list[str], codes: set[int]) -> tuple[float, float, int, float]:
    if len(tokens) != 4:
        raise _Bad(f"expected 4 values 'a b poe shift', found {len(tokens)}")
    a, b, _, shift = (
        _parse_number(t, f"DF {w}") for t, w in zip(tokens, ("a", "b", "poe", "shift"), strict=True)
    )
    poe = _parse_whole(tokens[2], "poe", 0, None)
    if a < 0 or b < 0:
        raise _Bad("expected a >= 0 and b >= 0 (tenths of a metre)")
    if max(a, b, abs(shift)) > MAX_LENGTH:
        raise _Bad(f"expected a, b and |shift| <= {MAX_LENGTH:g} tenths of a metre")
    if poe == 0 and DF_CODES & codes:
        raise _Bad("expected poe >= 1: a dynamic-formation code (12-14) runs in this stage")
    return a, b, poe, shift


def _co_values(tokens: list[str]) -> tuple[float, float, float, float, float, float]:
    if len(tokens) != 6:
        raise _Bad(
            f"expected 6 values 'xinit yinit vxinit vyinit alphax alphay', found {len(tokens)}"
        )
    names = ("xinit", "yinit", "vxinit", "vyinit", "alphax", "alphay")
    co = tuple(_parse_number(t, f"CO {w}") for t, w in zip(tokens, names, strict=True))
    if max(abs(v) for v in co[:4]) > MAX_LENGTH:
        raise _Bad(f"expected |xinit|, |yinit|, |vxinit|, |vyinit| <= {MAX_LENGTH:g}")
    if max(abs(v) for v in co[4:]) > MAX_ALPHA:
        raise _Bad(
            f"expected |alphax|, |alphay| <= {MAX_ALPHA:g} 1/s^2 (an oscillation period of at "
            f"least 0.63 s), found {max(co[4:], key=abs):g}"
        )
    return co  # type: ignore[return-value]


def _is_header(line: _Line) -> bool:
    """A section header: alone on its line, or (the sparse form) a CM#/LA# with its rule."""
    head = line.tokens[0]
    if len(line.tokens) > 1:
        match = _HEADER.match(head)
        return bool(match) and match.group(1).upper() in ("CM", "LA")
    return bool(_HEADER.match(head)) or head.upper() == SIM_HEADER


def _sim_section(lines: list[_Line], start: int, source: str) -> tuple[SimSettings, int]:
    """The settings of the SIM section whose header is lines[start], and the index after it."""
    settings, j = SimSettings(), start + 1
    while j < len(lines) and not _is_header(lines[j]):
        try:
            settings = apply_line(settings, lines[j].tokens)
        except SettingError as exc:
            raise EdfError(source, lines[j].number, str(exc)) from None
        j += 1
    return settings, j


def parse_edf(text: str, source: str = "<string>", name: str | None = None) -> Experiment:
    """Parse and validate the text of an .edf file."""
    lines = list(_lines(text.removeprefix("\ufeff")))
    sections: dict[int, dict[str, tuple[int, list[_Line]]]] = {}
    rules: dict[int, dict[str, list[str]]] = {}  # sparse form: the rule after CM# / LA#
    sim: SimSettings | None = None
    i, n = 0, None
    if not lines:
        raise EdfError(source, None, "the file is empty; expected sections CM1, LA1, DF1, CO1")
    try:
        n = topology.team_size(lines[0].tokens)
    except topology.TopologyError as exc:
        raise EdfError(source, lines[0].number, exc.message) from None
    sparse = n is not None
    i = int(sparse)
    while i < len(lines):
        head = lines[i]
        if _is_header(head) and head.tokens[0].upper() == SIM_HEADER:
            if sim is not None:
                raise EdfError(source, head.number, "section SIM appears twice")
            sim, i = _sim_section(lines, i, source)
            continue
        match = _HEADER.match(head.tokens[0])
        if match and len(head.tokens) > 1:
            if not (sparse and match.group(1).upper() in ("CM", "LA")):
                match = None
            else:
                rules.setdefault(int(match.group(2)), {})[match.group(1).upper()] = head.tokens[1:]
        if not match:
            raise EdfError(
                source,
                head.number,
                "expected a section header (CM#, LA#, DF#, CO#, SIM), found "
                f"{' '.join(head.tokens)[:80]!r}",
            )
        kind, number = match.group(1).upper(), int(match.group(2))
        if not 1 <= number <= MAX_STAGES:
            raise EdfError(source, head.number, f"expected a stage number 1-9, found {number}")
        stage_sections = sections.setdefault(number, {})
        if kind in stage_sections:
            raise EdfError(source, head.number, f"section {kind}{number} appears twice")
        body_len = 1
        if kind == "CM":
            body = []
            j = i + 1
            while j < len(lines) and not _is_header(lines[j]):
                body.append(lines[j])
                j += 1
            if n is None:
                n = len(body)
            body_len = len(body)
        body = lines[i + 1 : i + 1 + body_len]
        if kind != "CM" and (not body or _is_header(body[0])):
            raise EdfError(source, head.number, f"section {kind}{number} has no values")
        stage_sections[kind] = (head.number, body)
        i += 1 + body_len
    if not sections:
        raise EdfError(source, None, "no stages; expected sections CM1, LA1, DF1, CO1")
    numbers = sorted(sections)
    if numbers != list(range(1, len(numbers) + 1)):
        missing = min(set(range(1, max(numbers) + 1)) - set(numbers))
        raise EdfError(source, None, f"stage {missing} is missing; stages must run 1, 2, ...")
    stages = [
        _stage(number, sections[number], n or 0, source, rules.get(number, {}))
        for number in numbers
    ]
    return Experiment(name or Path(source).stem, stages, source, sim or SimSettings())


def _stage(number: int, found: dict, n: int, src: str, rules: dict | None = None) -> Stage:
    try:
        return _stage_checked(number, found, n, src, rules or {})
    except topology.TopologyError as exc:
        raise EdfError(src, exc.line or found["CM"][0], exc.message) from None


def _stage_checked(number: int, found: dict, n: int, src: str, rules: dict) -> Stage:
    for kind in SECTIONS:
        if kind not in found:
            last = max(line for line, _ in found.values())
            raise EdfError(src, last, f"stage {number} has no {kind}{number} section")
    cm_head, rows = found["CM"]
    head = cm_head
    if "CM" in rules:
        matrix = topology.stage_matrix(rules["CM"], [(r.number, r.tokens) for r in rows], n)
    elif len(rows) != n or n == 0:
        raise EdfError(
            src,
            head,
            f"CM{number} has {len(rows)} rows; expected {n} (the size of CM1)"
            if n
            else f"CM{number} has no rows",
        )
    else:
        matrix = _dense_matrix(rows, n, src)
    head, (la,) = found["LA"][0], found["LA"][1][:1]
    if "LA" in rules:
        if rules["LA"] != ["rule"]:
            raise EdfError(src, head, f"expected 'LA{number} rule', found {rules['LA']!r}")
        code = lambda t: _whole(t, src, la.number, "a leader code", 0, MAX_CODE)  # noqa: E731
        leader_tokens = [str(c) for c in topology.leaders(la.tokens, n, la.number, code)]
    else:
        leader_tokens = la.tokens
    df_line, co_line = found["DF"][1][0], found["CO"][1][0]
    stage, problems = stage_problems(matrix, leader_tokens, df_line.tokens, co_line.tokens)
    if stage is None:
        first = problems[0]
        lines = {"la": la.number, "df": df_line.number, "co": co_line.number}
        if first.field == "cm":
            dense = "CM" not in rules and first.row is not None and first.row < len(rows)
            line = rows[first.row].number if dense else cm_head
        else:
            line = lines[first.field]
        raise EdfError(src, line, first.message)
    return stage


def _dense_matrix(rows: list[_Line], n: int, src: str) -> np.ndarray:
    """The rows' entries as whole numbers (their 0/1 and diagonal rules: `stage_problems`)."""
    matrix = np.zeros((n, n), dtype=int)
    for r, row in enumerate(rows):
        if len(row.tokens) != n:
            raise EdfError(src, row.number, f"expected {n} matrix entries, found {len(row.tokens)}")
        for c, token in enumerate(row.tokens):
            matrix[r, c] = _whole(token, src, row.number, "a matrix entry 0 or 1", 0, None)
    return matrix


def read_edf(path: str | Path) -> Experiment:
    """Read and validate an .edf file: a regular file of at most MAX_BYTES (a FIFO or a
    device is refused before it is opened); a UTF-8 byte-order mark is skipped."""
    path = Path(path)
    try:
        data = read_input_file(path, MAX_BYTES)
    except InputFileError as exc:
        raise EdfError(str(path), None, str(exc)) from None
    text = data.decode("latin-1")
    return parse_edf(text, str(path), path.stem)


def _fmt(value: float) -> str:
    value = float(value)
    return str(int(value)) if value.is_integer() else repr(value)


def format_edf(experiment: Experiment, pad: bool = False) -> str:
    """The file text; `pad` repeats the last stage up to nine, as the 2008 GUI wrote."""
    stages = list(experiment.stages)
    if pad:
        stages += [stages[-1]] * (MAX_STAGES - len(stages))
    out: list[str] = []
    sparse = any(topology.sp.issparse(stage.matrix) for stage in stages)
    if sparse:
        out.append(f"{topology.ROBOTS_KEYWORD} {experiment.n}")
    for number, stage in enumerate(stages, start=1):
        if topology.sp.issparse(stage.matrix):
            out.append(f"CM{number} edges")
            out.extend(topology.format_matrix(stage.matrix))
        else:
            out.append(f"CM{number}")
            out.extend(" ".join(str(int(v)) for v in row) for row in stage.matrix)
        if sparse:
            out.append(f"LA{number} rule")
            out.append(topology.format_leaders(stage.leaders))
        else:
            out.append(f"LA{number}")
            out.append(" ".join(str(int(v)) for v in stage.leaders))
        out.append(f"DF{number}")
        out.append(" ".join(_fmt(v) for v in stage.df))
        out.append(f"CO{number}")
        out.append(" ".join(_fmt(v) for v in stage.co))
    out.extend(format_lines(experiment.sim))
    return "\n".join(out) + "\n"


def write_edf(experiment: Experiment, path: str | Path, pad: bool = False) -> None:
    """Validate by re-parsing, then write the file."""
    text = format_edf(experiment, pad)
    parse_edf(text, str(path))
    Path(path).write_text(text, encoding="ascii")


def example_path(name: str) -> Path:
    """Path of a shipped example experiment (e.g. 'chapter2')."""
    path = Path(__file__).parent / "examples" / f"{name}.edf"
    if not path.exists():
        raise FileNotFoundError(f"no example experiment named {name!r}")
    return path


def example_names() -> list[str]:
    return sorted(p.stem for p in (Path(__file__).parent / "examples").glob("*.edf"))
