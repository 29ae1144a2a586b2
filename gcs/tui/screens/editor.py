"""Experiment editor (thesis fig. 2.2): stages 1-9, matrix toggles, leader codes, DF and CO.

The form's values are checked field by field (`check_stage`, no Textual) and the message is
shown next to the field at fault; nothing is written unless every stage is valid.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path

import numpy as np
from textual.app import ComposeResult, SystemCommand
from textual.containers import Horizontal, Vertical
from textual.message import Message
from textual.widgets import Button, Input, Label, OptionList, Static

from controllers.base import CODE_NAMES
from controllers.ellipse import ellipse_slots
from controllers.formation import circle_offsets
from gcs.experiment.edf import (
    DF_CODES,
    MAX_STAGES,
    EdfError,
    Experiment,
    Stage,
    read_edf,
    stage_problems,
    write_edf,
)
from gcs.tui.model import Console, display_path
from gcs.tui.screens.dialogs import ConfirmScreen
from gcs.tui.widgets.map import MapView, Robot, Scene, robot_colour
from gcs.tui.widgets.matrix import MatrixGrid

DF_NAMES = ("a", "b", "poe", "shift")
CO_NAMES = ("xinit", "yinit", "vxinit", "vyinit", "alphax", "alphay")
FORMATION_RADIUS = 1.0


def check_stage(
    matrix: np.ndarray, la_text: str, df_texts: list[str], co_texts: list[str]
) -> tuple[Stage | None, dict[str, str]]:
    """(the stage, {}) or (None, {field: message}) with fields 'cm', 'la', 'df', 'co': the
    rules of `gcs.experiment.edf.stage_problems`, the ones the file reader applies."""
    stage, problems = stage_problems(
        np.asarray(matrix).astype(int), la_text.split(), list(df_texts), list(co_texts)
    )
    return stage, {p.field: p.message for p in problems}


def _num(v: float) -> str:
    v = float(v)
    return str(int(v)) if v.is_integer() else repr(v)


def preview_scene(stage: Stage | None) -> Scene:
    """Formation slots of a stage about a virtual centre at the origin heading +x."""
    scene = Scene(extent=(-2.0, 2.0, -2.0, 2.0), walls=None)
    scene.vc = (0.0, 0.0)
    if stage is None:
        return scene
    active = stage.leaders != 0
    n_active = int(active.sum())
    if not n_active:
        return scene
    if DF_CODES & set(stage.leaders.tolist()):
        a, b, poe, shift = stage.shape_m
        slots = ellipse_slots(a, b, max(poe, 1), n_active, shift)
        t = np.linspace(0, 2 * math.pi, 160)
        scene.curves.append((np.column_stack((a * np.cos(t), b * np.sin(t))), "grey50"))
    else:
        slots = circle_offsets(active, FORMATION_RADIUS)[active]
        t = np.linspace(0, 2 * math.pi, 160)
        r = FORMATION_RADIUS
        scene.curves.append((np.column_stack((r * np.cos(t), r * np.sin(t))), "grey50"))
    for (x, y), i in zip(slots, np.flatnonzero(active), strict=False):
        scene.robots.append(Robot(str(i + 1), float(x), float(y), 0.0, robot_colour(int(i))))
    return scene


class EditorPane(Horizontal):
    """Stages list and file on the left, the stage's fields in the middle, a preview right."""

    class Saved(Message):
        """An experiment file was written (the Experiments tab lists it at once)."""

        def __init__(self, path: Path):
            super().__init__()
            self.path = path

    def __init__(self, console: Console, **kwargs):
        super().__init__(**kwargs)
        self.gcs = console
        self.stages: list[Stage] = []
        self.selected = 0
        self.saved: Path | None = None

    @property
    def n(self) -> int:
        return self.query_one(MatrixGrid).n

    def compose(self) -> ComposeResult:
        with Vertical(id="ed-left"):
            yield Label("Stages")
            yield OptionList(id="ed-stages", compact=True)
            with Horizontal(classes="ed-buttons"):
                yield Button("Add", id="ed-add", compact=True)
                yield Button("Repl", id="ed-replace", compact=True)
                yield Button("Del", id="ed-remove", compact=True)
            with Horizontal(classes="ed-row"):
                yield Label("robots ", classes="ed-n-label")
                yield Input("4", id="ed-n", compact=True, restrict=r"[0-9]*", max_length=2)
            yield Label("file")
            yield Input("", id="ed-file", compact=True)
            with Horizontal(classes="ed-buttons"):
                yield Button("Save", id="ed-save", variant="primary", compact=True)
                yield Button("Open", id="ed-open", compact=True)
                yield Button("New", id="ed-new", compact=True)
            yield Static("", id="err-file", classes="error")
        with Vertical(id="ed-fields"):
            yield Label("CM  matrix: row i receives from j")
            yield MatrixGrid(4, id="ed-matrix")
            yield Static("", id="err-cm", classes="error")
            with Horizontal(classes="ed-row"):
                yield Label("LA ", classes="ed-label")
                yield Input("", id="ed-la", compact=True)
            yield Static("", id="ed-la-names", classes="hint")
            yield Static("", id="err-la", classes="error")
            with Horizontal(classes="ed-row"):
                yield Label("DF ", classes="ed-label")
                for name in DF_NAMES:
                    yield Input(
                        "0", id=f"ed-df-{name}", compact=True, classes="num", placeholder=name
                    )
            yield Static("   a b shift in 0.1 m; poe points", classes="hint")
            yield Static("", id="err-df", classes="error")
            with Horizontal(classes="ed-row"):
                yield Label("CO ", classes="ed-label")
                for name in CO_NAMES:
                    yield Input(
                        "0", id=f"ed-co-{name}", compact=True, classes="num", placeholder=name
                    )
            yield Static("   x y vx vy init (m, m/s); alpha x y", classes="hint")
            yield Static("", id="err-co", classes="error")
        with Vertical(id="ed-preview-box"):
            yield Label("formation preview", id="ed-preview-title")
            yield MapView(id="ed-preview")

    def on_mount(self) -> None:
        if self.gcs.experiment is not None:
            self.load(self.gcs.experiment)

    # --- form <-> stages -----------------------------------------------------------------
    def load(self, exp: Experiment | None) -> None:
        if exp is None:
            return
        self.stages = list(exp.stages)
        self.selected = 0
        folder = self.gcs.logs_dir.resolve().parent / "experiments"
        self.query_one("#ed-file", Input).value = display_path(folder / f"{exp.name}.edf")
        self.query_one("#ed-n", Input).value = str(exp.n)
        self.show_stage(self.stages[0])
        self.refresh_list()
        self.clear_errors()

    def show_stage(self, stage: Stage) -> None:
        self.query_one(MatrixGrid).set_matrix(stage.matrix)
        self.query_one("#ed-n", Input).value = str(stage.n)
        self.query_one("#ed-la", Input).value = " ".join(str(int(v)) for v in stage.leaders)
        for name, v in zip(DF_NAMES, stage.df, strict=True):
            self.query_one(f"#ed-df-{name}", Input).value = _num(v)
        for name, v in zip(CO_NAMES, stage.co, strict=True):
            self.query_one(f"#ed-co-{name}", Input).value = _num(v)
        self.update_names()
        self.update_preview(stage)

    def refresh_list(self) -> None:
        ol = self.query_one("#ed-stages", OptionList)
        ol.clear_options()
        for k, stage in enumerate(self.stages):
            codes = " ".join(str(int(c)) for c in stage.leaders)
            ol.add_option(f"{k + 1}: {codes}"[:18])
        if self.stages:
            ol.highlighted = min(self.selected, len(self.stages) - 1)

    def form_stage(self) -> tuple[Stage | None, dict[str, str]]:
        grid = self.query_one(MatrixGrid)
        la = self.query_one("#ed-la", Input).value
        df = [self.query_one(f"#ed-df-{n}", Input).value.strip() for n in DF_NAMES]
        co = [self.query_one(f"#ed-co-{n}", Input).value.strip() for n in CO_NAMES]
        return check_stage(grid.matrix, la, df, co)

    def show_errors(self, errors: dict[str, str]) -> None:
        for key in ("cm", "la", "df", "co", "file"):
            self.query_one(f"#err-{key}", Static).update(errors.get(key, ""))

    def clear_errors(self) -> None:
        self.show_errors({})

    def update_names(self) -> None:
        tokens = self.query_one("#ed-la", Input).value.split()
        names = []
        for k, tok in enumerate(tokens):
            name = CODE_NAMES.get(int(tok), "?") if tok.isdigit() else "?"
            names.append(f"{k + 1}:{name}")
        self.query_one("#ed-la-names", Static).update("   " + "; ".join(names))

    def update_preview(self, stage: Stage | None = None) -> None:
        if stage is None:
            stage, _ = self.form_stage()
        self.query_one("#ed-preview", MapView).set_scene(preview_scene(stage))

    # --- operations ----------------------------------------------------------------------
    def add_stage(self) -> bool:
        stage, errors = self.form_stage()
        self.show_errors(errors)
        if stage is None:
            return False
        if len(self.stages) >= MAX_STAGES:
            self.show_errors({"file": f"an experiment has at most {MAX_STAGES} stages"})
            return False
        if self.stages and self.stages[0].n != stage.n:
            self.show_errors({"cm": f"every stage needs {self.stages[0].n} robots"})
            return False
        self.stages.append(stage)
        self.selected = len(self.stages) - 1
        self.refresh_list()
        return True

    def replace_stage(self) -> bool:
        if not self.stages:
            return self.add_stage()
        stage, errors = self.form_stage()
        self.show_errors(errors)
        if stage is None:
            return False
        if len(self.stages) > 1 and any(
            s.n != stage.n for s in self.stages if s is not self.stages[self.selected]
        ):
            self.show_errors({"cm": f"every stage needs {self.stages[0].n} robots"})
            return False
        self.stages[self.selected] = stage
        self.refresh_list()
        return True

    def remove_stage(self) -> None:
        if not self.stages:
            return
        del self.stages[self.selected]
        self.selected = max(0, min(self.selected, len(self.stages) - 1))
        self.refresh_list()
        if self.stages:
            self.show_stage(self.stages[self.selected])

    def new(self, n: int = 4) -> None:
        self.stages = []
        self.selected = 0
        stage = Stage(np.zeros((n, n), dtype=int), np.zeros(n, dtype=int), (0, 0, 0, 0), (0,) * 6)
        self.show_stage(stage)
        folder = self.gcs.logs_dir.resolve().parent / "experiments"
        self.query_one("#ed-file", Input).value = display_path(folder / "new.edf")
        self.refresh_list()
        self.clear_errors()

    def save(self) -> Path | None:
        """Apply the form to the selected stage, check everything, write; None on error or
        while the operator is asked whether to replace an existing file."""
        stage, errors = self.form_stage()
        if stage is None:
            self.show_errors(errors)
            self.app.notify("not saved: fix the fields in red", severity="error")
            return None
        ok = self.replace_stage() if self.stages else self.add_stage()
        if not ok:
            return None
        name = self.query_one("#ed-file", Input).value.strip()
        if not name:
            self.show_errors({"file": "give a file name ending in .edf"})
            return None
        path = Path(name)
        if path.suffix.lower() != ".edf":
            path = path.with_suffix(".edf")
        if path.exists() and path != self.saved:

            def answer(yes: bool | None) -> None:
                if yes:
                    self.write(path)

            self.app.push_screen(
                ConfirmScreen(f"{path.name} exists. Replace it?", "Replace", "Keep"), answer
            )
            return None
        return self.write(path)

    def write(self, path: Path) -> Path | None:
        exp = Experiment(path.stem, list(self.stages), str(path))
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            write_edf(exp, path)
        except EdfError as exc:
            self.show_errors(
                {"file": exc.message if exc.line is None else f"line {exc.line}: {exc.message}"}
            )
            return None
        except OSError as exc:
            self.show_errors({"file": f"cannot write {path}: {exc.strerror}"})
            return None
        self.clear_errors()
        self.saved = path
        self.query_one("#err-file", Static).update(f"saved {path.name}")
        self.gcs.events.add("editor", f"saved {path}")
        self.post_message(self.Saved(path))
        return path

    def unsaved(self) -> bool:
        """The form differs from the highlighted stage as stored (or does not check)."""
        if not self.stages:
            return False
        stage, errors = self.form_stage()
        return bool(errors) or stage != self.stages[self.selected]

    def open(self) -> bool:
        name = self.query_one("#ed-file", Input).value.strip()
        try:
            exp = read_edf(name)
        except EdfError as exc:
            self.show_errors({"file": str(exc)})
            return False
        self.load(exp)
        return True

    # --- events --------------------------------------------------------------------------
    def on_button_pressed(self, event: Button.Pressed) -> None:
        actions = {
            "ed-add": self.add_stage,
            "ed-replace": self.replace_stage,
            "ed-remove": self.remove_stage,
            "ed-save": self.save,
            "ed-open": self.open,
            "ed-new": lambda: self.new(self.n),
        }
        if event.button.id in actions:
            event.stop()
            actions[event.button.id]()

    def on_option_list_option_highlighted(self, event: OptionList.OptionHighlighted) -> None:
        i = event.option_index
        if event.option_list.id != "ed-stages" or i >= len(self.stages) or i == self.selected:
            return
        if not self.unsaved():
            self.selected = i
            self.show_stage(self.stages[i])
            return
        shown = self.selected

        def answer(discard: bool | None) -> None:
            if discard:
                self.selected = i
                self.show_stage(self.stages[i])
            else:
                event.option_list.highlighted = shown

        question = f"Stage {shown + 1} has edits not applied (Repl keeps them). Discard them?"
        self.app.push_screen(ConfirmScreen(question, "Discard", "Keep editing"), answer)

    def on_input_changed(self, event: Input.Changed) -> None:
        if event.input.id == "ed-n":
            if event.value.isdigit() and 1 <= int(event.value) <= 20 and int(event.value) != self.n:
                self.query_one(MatrixGrid).resize_to(int(event.value))
        elif event.input.id == "ed-la":
            self.update_names()
        if self.is_mounted:
            self.update_preview()

    def on_matrix_grid_changed(self, event: MatrixGrid.Changed) -> None:
        self.update_preview()

    def commands(self) -> Iterable[SystemCommand]:
        yield SystemCommand("Editor: save experiment", "Check and save as .edf", self.save)
        yield SystemCommand("Editor: add stage", "Add the form as a new stage", self.add_stage)
        yield SystemCommand(
            "Editor: replace stage", "Replace the selected stage", self.replace_stage
        )
        yield SystemCommand("Editor: remove stage", "Remove the selected stage", self.remove_stage)
        yield SystemCommand(
            "Editor: new experiment", "Start an empty experiment", lambda: self.new(self.n)
        )
        yield SystemCommand("Editor: open file", "Open the .edf file named in the form", self.open)
