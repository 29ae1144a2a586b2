"""Tables beyond Textual's own DataTable."""

from __future__ import annotations

from textual.widgets import DataTable


class ThumbSyncedTable(DataTable):
    """A DataTable whose scrollbar thumb shows where it is scrolled to from the moment the bar
    appears. Textual moves the thumb only when scroll_y changes while the bar is shown, so a
    table filled and scrolled to its end before the layout that shows its bar drew the thumb
    at the top (the UAV tab's command list, in about half of its snapshots)."""

    def watch_show_vertical_scrollbar(self, shown: bool) -> None:
        if shown:
            self.vertical_scrollbar.position = self.scroll_y
