"""Tables beyond Textual's own DataTable."""

from __future__ import annotations

from rich.text import Text
from textual.widget import Widget
from textual.widgets import DataTable


class ThumbSyncedTable(DataTable):
    """A DataTable whose scrollbar thumb shows where it is scrolled to from the moment the bar
    appears. Textual moves the thumb only when scroll_y changes while the bar is shown, so a
    table filled and scrolled to its end before the layout that shows its bar drew the thumb
    at the top (the UAV tab's command list, in about half of its snapshots)."""

    def watch_show_vertical_scrollbar(self, shown: bool) -> None:
        if shown:
            self.vertical_scrollbar.position = self.scroll_y


class TextTable(Widget):
    """A fixed table of live values drawn as one Text: a changed cell repaints this widget
    only (no layout pass, no per-cell render cache), so 5 Hz updates stay cheap. DataTable
    re-rendered every line for any changed cell: the largest cost of the live tabs."""

    DEFAULT_CSS = "TextTable { height: auto; width: 1fr; }"

    def __init__(self, columns: list[tuple[str, str, int]], **kwargs):
        """columns: (label, key, width in cells)."""
        super().__init__(**kwargs)
        self.columns = columns
        self.rows: dict[str, dict[str, str | Text]] = {}
        self.heights: dict[str, int] = {}
        self.renders = 0

    @property
    def row_count(self) -> int:
        return len(self.rows)

    def add_row(self, key: str, *values: str | Text, height: int = 1) -> None:
        self.rows[key] = {col: v for (_, col, _), v in zip(self.columns, values, strict=False)}
        self.heights[key] = height
        self.refresh(layout=True)

    def clear(self) -> None:
        self.rows.clear()
        self.heights.clear()
        self.refresh(layout=True)

    def get_cell(self, row: str, column: str) -> str | Text:
        return self.rows[row].get(column, "")

    def update_cell(self, row: str, column: str, value: str | Text) -> None:
        cells = self.rows[row]
        old = cells.get(column)
        style = lambda v: v.style if isinstance(v, Text) else ""  # noqa: E731
        if old != value or style(old) != style(value):  # Text equality ignores the base style
            cells[column] = value
            self.refresh()

    def get_content_height(self, container, viewport, width: int) -> int:
        return 1 + sum(self.heights.values())

    def render(self) -> Text:
        self.renders += 1
        out = Text(no_wrap=True, overflow="ellipsis")
        for label, _, width in self.columns:
            out.append(f"{label:<{width}} "[: width + 1], "bold")
        for key, cells in self.rows.items():
            height = self.heights[key]
            lines: list[list[Text]] = [[] for _ in range(height)]
            for _, col, width in self.columns:
                value = cells.get(col, "")
                text = value if isinstance(value, Text) else Text(str(value))
                parts = text.split("\n", allow_blank=True) if height > 1 else [text]
                for k in range(height):
                    part = parts[k].copy() if k < len(parts) else Text("")
                    part.truncate(width, overflow="ellipsis", pad=True)
                    part.append(" ")
                    lines[k].append(part)
            for line in lines:
                out.append("\n")
                for part in line:
                    out.append_text(part)
        return out
