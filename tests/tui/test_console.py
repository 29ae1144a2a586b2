"""Pilot tests: the real console on the embedded robot simulator."""

from __future__ import annotations

import numpy as np
from textual.widgets import Input, Static

from gcs.experiment.edf import read_edf
from gcs.runner import RunConfig, run_experiment
from gcs.tui.app import GcsApp, build_app, parse_robot_links
from gcs.tui.screens.dialogs import ConfirmScreen
from gcs.tui.screens.editor import EditorPane
from gcs.tui.screens.logs import LogsPane
from gcs.tui.widgets.map import MapView
from gcs.tui.widgets.matrix import MatrixGrid
from gcs.tui.widgets.tables import TextTable
from tests.tui.conftest import click, wait_for, wait_workers


def cells(app: GcsApp, column: str) -> list[str]:
    table = app.query_one("#robot-table", TextTable)
    return [str(table.get_cell(row, column)) for row in ("1", "2", "3", "4")]


async def test_run_example_poses_change_and_map_redraws(robots_app):
    app = robots_app
    async with app.run_test(size=(80, 24)) as pilot:
        assert cells(app, "x") == ["-"] * 4
        await pilot.press("f5")
        assert await wait_for(pilot, lambda: cells(app, "x") != ["-"] * 4, 5.0)
        first = cells(app, "x") + cells(app, "y")
        map_view = app.query_one("#map", MapView)
        renders = map_view.renders
        assert await wait_for(pilot, lambda: cells(app, "x") + cells(app, "y") != first, 3.0)
        assert await wait_for(pilot, lambda: map_view.renders > renders + 2, 3.0)
        assert map_view.scene.robots and map_view.scene.vc is not None
        assert "stage 1/9" in app.query_one("#exp-status").text
        # quitting while a run goes on asks first; "n" keeps the app and the run
        await pilot.press("ctrl+q")
        await pilot.pause()
        assert isinstance(app.screen, ConfirmScreen)
        await pilot.press("n")
        await pilot.pause()
        assert app.gcs.running and app.is_running
        await pilot.press("f6")
        await wait_workers(app)
        assert not app.gcs.running
        assert app.gcs.experiments.result is not None
        assert app.gcs.experiments.result.stopped_early


async def test_quit_without_run_needs_no_confirmation(robots_app):
    async with robots_app.run_test(size=(80, 24)) as pilot:
        await pilot.press("ctrl+q")
        await pilot.pause()
    assert robots_app.return_value == 0


async def test_tabs_reachable_by_keys_and_palette_lists_operations(robots_app):
    app = robots_app
    async with app.run_test(size=(80, 24)) as pilot:
        for key, tab in (("f2", "editor"), ("f3", "uav"), ("f4", "logs"), ("f1", "experiments")):
            await pilot.press(key)
            await pilot.pause()
            assert app.query_one("#tabs").active == tab
        titles = [c.title for c in app.get_system_commands(app.screen)]
        for needed in (
            "Run experiment",
            "Stop experiment",
            "Editor: save experiment",
            "Logs: export .mat",
        ):
            assert needed in titles


async def test_robot_table_dialog_disables_a_robot(robots_app):
    app = robots_app
    async with app.run_test(size=(80, 24)) as pilot:
        app.action_robots()
        await pilot.pause()
        app.screen.query_one("#en-2").value = False
        app.screen.query_one("#link-3", Input).value = "tcp://127.0.0.1:8103"
        await pilot.click("#ok")
        await pilot.pause()
        assert [r.enabled for r in app.gcs.robots][:4] == [True, False, True, True]
        assert app.gcs.robots[2].link == "tcp://127.0.0.1:8103"
        assert app.gcs.run_config().links == {3: "tcp://127.0.0.1:8103"}
        assert app.query_one("#robot-table", TextTable).row_count == 3


def test_parse_robot_links():
    assert parse_robot_links(["1=tcp://h:1", "3=serial:///dev/ttyUSB0"]) == {
        1: "tcp://h:1",
        3: "serial:///dev/ttyUSB0",
    }


async def set_input(pilot, app, selector: str, value: str) -> None:
    app.query_one(selector, Input).value = value
    await pilot.pause()


async def test_editor_create_save_reload_same_values(robots_app, workdir):
    app = robots_app
    target = workdir / "experiments" / "mine.edf"
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f2")
        editor = app.query_one(EditorPane)
        editor.new(3)
        await pilot.pause()
        await set_input(pilot, app, "#ed-n", "3")
        # the matrix by keyboard: robot 2 receives from 1, robot 3 from 1 and 2
        grid = app.query_one(MatrixGrid)
        grid.focus()
        await pilot.press("down", "space", "down", "space", "right", "space")
        await set_input(pilot, app, "#ed-la", "14 13 13")
        for name, v in zip(("a", "b", "poe", "shift"), ("8", "5", "3", "1.5"), strict=True):
            await set_input(pilot, app, f"#ed-df-{name}", v)
        for name, v in zip(
            ("xinit", "yinit", "vxinit", "vyinit", "alphax", "alphay"),
            ["0", "0", "0.1", "0", "1", "2"],
            strict=True,
        ):
            await set_input(pilot, app, f"#ed-co-{name}", v)
        await click(pilot, "#ed-add")
        await set_input(pilot, app, "#ed-la", "3 1 1")
        await set_input(pilot, app, "#ed-df-poe", "0")
        await click(pilot, "#ed-add")
        await set_input(pilot, app, "#ed-file", str(target))
        await click(pilot, "#ed-save")
        await pilot.pause()
        assert target.exists(), app.query_one("#err-file", Static).content
        exp = read_edf(target)
        assert len(exp.stages) == 2
        s1, s2 = exp.stages
        assert s1.matrix.tolist() == [[0, 0, 0], [1, 0, 0], [1, 1, 0]]
        assert s1.leaders.tolist() == [14, 13, 13]
        assert s1.df == (8, 5, 3, 1.5) and s1.co == (0, 0, 0.1, 0, 1, 2)
        assert s2.leaders.tolist() == [3, 1, 1] and s2.df[2] == 0
        # reload: a fresh form, then Open shows the same values
        editor.new(3)
        await set_input(pilot, app, "#ed-file", str(target))
        await click(pilot, "#ed-open")
        await pilot.pause()
        assert len(editor.stages) == 2
        assert editor.stages[0] == s1 and editor.stages[1] == s2
        assert app.query_one(MatrixGrid).matrix.tolist() == s1.matrix.tolist()
        assert app.query_one("#ed-la", Input).value == "14 13 13"
        assert app.query_one("#ed-df-shift", Input).value == "1.5"
        assert app.query_one("#ed-co-alphay", Input).value == "2"
        # the saved file is offered on the experiments tab
        assert any(p == target for _, p in app.gcs.choices())


async def test_bad_matrix_value_shows_message_and_saves_nothing(robots_app, workdir):
    app = robots_app
    target = workdir / "experiments" / "bad.edf"
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f2")
        await set_input(pilot, app, "#ed-file", str(target))
        grid = app.query_one(MatrixGrid)
        grid.focus()
        await pilot.press("right", "2")  # row 1, column 2 := 2
        assert grid.matrix[0, 1] == 2
        await click(pilot, "#ed-save")
        await pilot.pause()
        message = str(app.query_one("#err-cm", Static).content)
        assert "row 1, column 2" in message and "0 or 1" in message
        assert not target.exists()
        assert not target.parent.exists() or not list(target.parent.iterdir())
        # the diagonal is refused too, and a bad DF value is reported next to DF
        grid.focus()
        await pilot.press("0")  # row 1, column 2 back to 0
        grid.cursor = (1, 1)
        await pilot.press("1")  # a 1 on the diagonal
        await set_input(pilot, app, "#ed-df-a", "x")
        await click(pilot, "#ed-save")
        await pilot.pause()
        assert "diagonal" in str(app.query_one("#err-cm", Static).content)
        assert "expected DF a, found 'x'" in str(app.query_one("#err-df", Static).content)
        assert not target.exists()


async def test_logs_tab_lists_runs_plots_and_exports(workdir):
    logs = workdir / "logs"
    exp = read_edf(__import__("gcs.experiment.edf", fromlist=["x"]).example_path("chapter2"))
    result = run_experiment(RunConfig(exp, "circle", duration=3.0, logs_dir=logs))
    app = build_app(logs_dir=logs, uav_link=None)
    async with app.run_test(size=(80, 24)) as pilot:
        await pilot.press("f4")
        await pilot.pause()
        pane = app.query_one(LogsPane)
        assert pane.run == result.run_dir
        files = [p.name for p in pane.files]
        assert "robot1.txt" in files and "planner.txt" in files
        pane.select_file(result.run_dir / "robot1.txt")
        await pilot.pause()
        assert {"t", "x", "y", "theta"} <= set(pane.columns)
        assert pane.plot("x", "y")
        await pilot.click("#logs-mat")
        await wait_workers(app)
        await pilot.click("#logs-csv")
        await wait_workers(app)
        assert (result.run_dir / f"{result.run_dir.name}.mat").exists()
        assert (result.run_dir / "robot1.csv").exists()


def test_map_rasterise_places_robot_and_walls():
    from gcs.tui.widgets.map import Robot, Scene, rasterise

    scene = Scene(robots=[Robot("1", 0.0, 0.0, 0.0, "red")], vc=(1.0, 1.0))
    rows = ["".join(t for t, _ in runs) for runs in rasterise(scene, 40, 20)]
    assert len(rows) == 20 and all(len(r) == 40 for r in rows)
    assert sum(r.count("1") for r in rows) == 1 and sum(r.count("+") for r in rows) == 1
    centre = [i for i, r in enumerate(rows) if "1" in r][0]
    assert abs(centre - 10) <= 1
    assert rows[0].strip() and rows[-1].strip()  # the walls
    assert np.all([len(r) == 40 for r in rows])
