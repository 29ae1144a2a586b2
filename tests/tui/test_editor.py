"""The editor never loses work (issue 12 item 9)."""

from __future__ import annotations

from textual.widgets import Input, OptionList, Select

from gcs.tui.screens.dialogs import ConfirmScreen, FormScreen
from gcs.tui.screens.editor import EditorPane
from tests.tui.conftest import click


async def test_saved_file_is_offered_at_once_and_replacing_a_file_asks(robots_app, workdir):
    app = robots_app
    target = workdir / "experiments" / "mine.edf"
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f2")
        app.query_one("#ed-file", Input).value = str(target)
        await click(pilot, "#ed-save")
        await pilot.pause()
        assert target.exists()
        app.query_one("#exp-file", Select).value = str(target)  # refused if not offered
        # another file of that name: saving over it asks, and "keep" leaves it alone
        target.write_text(target.read_text() + "\n")
        before = target.read_text()
        app.query_one(EditorPane).saved = None
        await click(pilot, "#ed-save")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        assert "mine.edf exists" in str(app.screen.query_one("#question").content)
        await pilot.press("n")
        await pilot.pause()
        assert target.read_text() == before
        await click(pilot, "#ed-save")
        await pilot.pause()
        await pilot.press("y")
        await pilot.pause()
        assert target.read_text() != before


async def test_moving_the_stage_highlight_with_edits_asks(robots_app):
    app = robots_app
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f2")
        editor = app.query_one(EditorPane)
        stages = app.query_one("#ed-stages", OptionList)
        stages.highlighted = 1  # no edits: moves without a question
        await pilot.pause()
        assert editor.selected == 1 and not isinstance(app.screen, ConfirmScreen)
        app.query_one("#ed-df-a", Input).value = "7"
        await pilot.pause()
        stages.highlighted = 2
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")  # keep editing: the form and the highlight stay
        await pilot.pause()
        assert editor.selected == 1 and stages.highlighted == 1
        assert app.query_one("#ed-df-a", Input).value == "7"
        stages.highlighted = 2
        await pilot.pause()
        await pilot.press("y")
        await pilot.pause()
        assert editor.selected == 2 and app.query_one("#ed-df-a", Input).value != "7"


async def test_forms_open_on_their_first_field_and_esc_closes_the_keys_panel(robots_app):
    app = robots_app
    async with app.run_test(size=(80, 24)) as pilot:
        app.push_screen(FormScreen("t", [("a", "a", "1"), ("b", "b", "2")]))
        await pilot.pause()
        assert app.screen.focused.id == "f-a"
        await pilot.press("escape")
        await pilot.pause()
        app.action_robots()
        await pilot.pause()
        assert app.screen.focused.id == "en-1"
        await pilot.press("escape")
        await pilot.pause()
        app.action_show_help_panel()
        await pilot.pause()
        assert app.screen.query("HelpPanel")
        await pilot.press("escape")
        await pilot.pause()
        assert not app.screen.query("HelpPanel")
