"""Tab keys from every focus position (issue 12 item 8)."""

from __future__ import annotations

import pytest
from textual.widgets import Input, TabbedContent

from gcs.tui.widgets.matrix import MatrixGrid
from tests.tui.fakes import fixed_app

KEYS = {"experiments": ("f1", "1"), "editor": ("f2", "2"), "uav": ("f3", "3"), "logs": ("f4", "4")}
TYPES_DIGITS = (Input, MatrixGrid)
"""Widgets where a digit is text or a matrix entry, not a tab key."""


@pytest.mark.parametrize("tab", list(KEYS))
async def test_tab_keys_switch_from_every_focusable_widget(workdir, tab):
    """Every focusable widget of the tab: focus it, press the next tab's key (its F-key, or
    on alternate widgets its digit where a digit is not text), and the tab must change and
    stay changed. (One test per tab, so that the suite's workers share them.)"""
    app = fixed_app(workdir)
    app.live = False
    order = list(KEYS)
    other = order[(order.index(tab) + 1) % len(order)]
    async with app.run_test(size=(80, 24)) as pilot:
        tabs = app.query_one("#tabs", TabbedContent)
        await pilot.press(KEYS[tab][0])
        await pilot.pause()
        pane = app.query_one(f"#{tab}")
        widgets = [w for w in app.screen.focus_chain if pane in w.ancestors]
        assert len(widgets) >= 4, tab
        for n, widget in enumerate(widgets):
            widget.focus()
            await pilot.pause()
            assert app.focused is widget
            digit = n % 2 == 1 and not isinstance(widget, TYPES_DIGITS)
            await pilot.press(KEYS[other][1 if digit else 0])
            await pilot.pause()
            await pilot.pause()
            assert tabs.active == other, f"{KEYS[other]} from {widget!r} on {tab}"
            await pilot.press(KEYS[tab][0])
            await pilot.pause()
            assert tabs.active == tab
