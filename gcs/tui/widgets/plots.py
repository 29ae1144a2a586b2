"""Plots on textual-plotext: each widget owns its plot and is redrawn by the tick at 2-5 Hz."""

from __future__ import annotations

import numpy as np
from textual_plotext import PlotextPlot

PLOT_COLOURS = ["red", "green", "cyan", "magenta", "yellow", "white"]


class LinePlot(PlotextPlot):
    """Several named series against a shared x axis; `show(...)` replaces the data."""

    DEFAULT_CSS = "LinePlot { height: 1fr; min-height: 5; }"

    def __init__(self, title: str = "", xlabel: str = "", **kwargs):
        super().__init__(**kwargs)
        self._title, self._xlabel = title, xlabel
        self.draws = 0
        self.labels: list[str] = []
        """Labels of the series drawn last."""

    def on_mount(self) -> None:
        self.show([])

    def show(self, series: list[tuple[str, np.ndarray, np.ndarray, str]]) -> None:
        """series: (label, x, y, colour)."""
        plt = self.plt
        plt.clear_data()
        plt.clear_figure()
        plt.title(self._title)
        if self._xlabel:
            plt.xlabel(self._xlabel)
        for label, x, y, colour in series:
            ok = np.isfinite(x) & np.isfinite(y)
            if ok.any():
                plt.plot(
                    x[ok].tolist(), y[ok].tolist(), label=label, color=colour, marker="braille"
                )
        self.labels = [label for label, *_ in series]
        self.draws += 1
        self.refresh()
