"""Modal dialogs: confirmations, result lists and small forms."""

from __future__ import annotations

from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Grid, Horizontal, Vertical, VerticalScroll
from textual.screen import ModalScreen
from textual.widgets import Button, Checkbox, Input, Label, Static


class ConfirmScreen(ModalScreen[bool]):
    """Yes/no for an action that changes a vehicle's state or ends a run."""

    BINDINGS = [
        Binding("y", "answer(True)", "Yes"),
        Binding("n,escape", "answer(False)", "No"),
    ]

    def __init__(self, question: str, yes: str = "Yes", no: str = "No"):
        super().__init__()
        self.question, self.yes, self.no = question, yes, no

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog"):
            yield Static(self.question, id="question")
            with Horizontal(classes="dialog-buttons"):
                yield Button(f"{self.yes} (y)", variant="error", id="yes", compact=True)
                yield Button(f"{self.no} (n)", variant="primary", id="no", compact=True)

    def on_mount(self) -> None:
        self.query_one("#no", Button).focus()

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id == "yes")

    def action_answer(self, value: bool) -> None:
        self.dismiss(value)


class MessageScreen(ModalScreen[None]):
    """A titled list of lines (e.g. each sensor good or bad)."""

    BINDINGS = [Binding("escape,enter", "dismiss", "Close")]

    def __init__(self, title: str, lines: list[str]):
        super().__init__()
        self.title_text, self.lines = title, lines

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog"):
            yield Label(self.title_text, classes="dialog-title")
            yield Static("\n".join(self.lines), id="message-lines")
            yield Button("Close", id="close", compact=True)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(None)


class OkCancelScreen(ModalScreen):
    """A dialog with OK and Cancel: OK (or Enter in a field) calls `submit`, which dismisses
    with the result when it checks; Cancel or Esc dismisses with None."""

    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    @staticmethod
    def ok_cancel() -> Horizontal:
        return Horizontal(
            Button("OK", variant="primary", id="ok", compact=True),
            Button("Cancel", id="cancel", compact=True),
            classes="dialog-buttons",
        )

    def submit(self) -> None:
        raise NotImplementedError

    def on_button_pressed(self, event: Button.Pressed) -> None:
        if event.button.id == "cancel":
            self.dismiss(None)
        else:
            self.submit()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.submit()

    def action_cancel(self) -> None:
        self.dismiss(None)


class FormScreen(OkCancelScreen):
    """A form of labelled numeric fields; returns {name: float or None} or None if cancelled.

    An empty field returns None (for failsafes: that threshold disabled)."""

    def __init__(self, title: str, fields: list[tuple[str, str, str]], allow_empty: bool = True):
        """fields: (name, label with unit, initial text)."""
        super().__init__()
        self.title_text, self.fields, self.allow_empty = title, fields, allow_empty

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog"):
            yield Label(self.title_text, classes="dialog-title")
            with VerticalScroll(classes="form"):
                for name, label, value in self.fields:
                    with Horizontal(classes="form-row"):
                        yield Label(label, classes="form-label")
                        yield Input(value, id=f"f-{name}", compact=True, classes="form-input")
                        yield Static("", id=f"e-{name}", classes="error")
            yield self.ok_cancel()

    def on_mount(self) -> None:
        if self.fields:
            self.query_one(f"#f-{self.fields[0][0]}", Input).focus()

    def submit(self) -> None:
        out: dict[str, float | None] = {}
        bad = False
        for name, _, _ in self.fields:
            text = self.query_one(f"#f-{name}", Input).value.strip()
            err = self.query_one(f"#e-{name}", Static)
            if not text and self.allow_empty:
                out[name] = None
                err.update("")
                continue
            try:
                out[name] = float(text)
                err.update("")
            except ValueError:
                err.update("a number")
                bad = True
        if not bad:
            self.dismiss(out)


class RobotsScreen(OkCancelScreen):
    """The robot table: robot number, enabled, link (sim://, tcp://host:port, serial://...)."""

    def __init__(self, rows: list[tuple[int, bool, str]]):
        super().__init__()
        self.rows = rows

    def compose(self) -> ComposeResult:
        with Vertical(classes="dialog wide"):
            yield Label("Robots for the next run (link: sim://, tcp://HOST:PORT, serial:///dev/X)")
            with Grid(id="robots-grid"):
                for number, enabled, link in self.rows:
                    yield Checkbox(f"robot {number}", enabled, id=f"en-{number}", compact=True)
                    yield Input(link, id=f"link-{number}", compact=True)
            yield self.ok_cancel()

    def on_mount(self) -> None:
        if self.rows:
            self.query_one(f"#en-{self.rows[0][0]}", Checkbox).focus()

    def submit(self) -> None:
        out = []
        for number, _, _ in self.rows:
            enabled = self.query_one(f"#en-{number}", Checkbox).value
            link = self.query_one(f"#link-{number}", Input).value.strip() or "sim://"
            out.append((enabled, link))
        self.dismiss(out)


class WorldScreen(OkCancelScreen):
    """The simulated world of the next run: arena WxH or none, obstacle boxes, ghost mode."""

    def __init__(self, world):
        super().__init__()
        self.world = world

    def compose(self) -> ComposeResult:
        arena, boxes = self.world.texts()
        with Vertical(classes="dialog wide"):
            yield Label("Simulated world of the next run", classes="dialog-title")
            with Horizontal(classes="form-row"):
                yield Label("arena WxH m or none", classes="form-label")
                yield Input(arena, id="w-arena", compact=True, classes="form-input")
            with Horizontal(classes="form-row"):
                yield Label("obstacles x0,y0,x1,y1;…", classes="form-label")
                yield Input(boxes, id="w-obstacles", compact=True)
            yield Checkbox("ghost: robots pass through each other", self.world.ghost, id="w-ghost")
            yield Static("", id="w-error", classes="error")
            yield self.ok_cancel()

    def on_mount(self) -> None:
        self.query_one("#w-arena", Input).focus()

    def submit(self) -> None:
        from gcs.tui.model import parse_world

        try:
            world = parse_world(
                self.query_one("#w-arena", Input).value,
                self.query_one("#w-obstacles", Input).value,
                self.query_one("#w-ghost", Checkbox).value,
            )
        except ValueError as exc:
            self.query_one("#w-error", Static).update(str(exc))
            return
        self.dismiss(world)
