"""Where each robot's body lives: the embedded simulator, or a link to a real or remote robot.

`Fleet` gives the runner one vectorised view of the team: observe every robot's odometry,
command every robot, advance time. Embedded robots are stepped in the pymunk world; robots
on links (ARCOS over TCP or serial) move on their own, so runs with links use the wall clock.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from sim.world import World, WorldConfig


class LinkError(RuntimeError):
    """A robot link that could not be opened, named by robot number and URL."""


class RobotLink(Protocol):
    """A robot reached over a wire protocol (see gcs/runner/arcos_link.py)."""

    def open(self, initial_pose: tuple[float, float, float] | None) -> None: ...
    def command(self, v: float, omega: float) -> None: ...
    def pose(self) -> tuple[float, float, float]: ...
    def velocity(self) -> tuple[float, float]: ...
    def healthy(self) -> bool: ...
    def close(self) -> None: ...


def open_link(url: str) -> RobotLink:
    """A robot link for a URL (tcp://host:port, serial:///dev/ttyX, pyserial URLs); a URL that
    is malformed or names no robot link is a ValueError with one line (drivers/urls.py)."""
    from gcs.runner.arcos_link import ArcosRobotLink

    return ArcosRobotLink(url)


class Fleet:
    """The enabled robots of a run, by 0-based robot index into the experiment's matrix."""

    def __init__(
        self,
        n: int,
        enabled: np.ndarray,
        placement: np.ndarray,
        world_config: WorldConfig,
        links: dict[int, RobotLink] | None = None,
    ):
        self.n = n
        self.enabled = np.asarray(enabled, dtype=bool)
        self.links = dict(links or {})
        self.world = World(world_config)
        self._sim_rows: list[int] = []
        for row, pose in zip(np.flatnonzero(self.enabled), placement, strict=True):
            if row in self.links:
                try:
                    self.links[row].open(tuple(float(v) for v in pose))
                except Exception as exc:  # any transport or protocol failure, reported plainly
                    url = getattr(self.links[row], "url", "?")
                    raise LinkError(f"robot {row + 1} ({url}): {exc}") from exc
            else:
                self.world.add_robot(tuple(float(v) for v in pose))
                self._sim_rows.append(row)
        self.sim_rows = np.array(self._sim_rows, dtype=int)
        self._all_simulated = not self.links and len(self.sim_rows) == n

    def observe(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(odometry poses, measured v/ω, true poses) with NaN rows for absent robots."""
        if self._all_simulated:  # the world's rows are the team's rows
            return self.world.observe()
        pose = np.full((self.n, 3), np.nan)
        vel = np.full((self.n, 2), np.nan)
        true = np.full((self.n, 3), np.nan)
        if len(self.sim_rows):
            rows = self.sim_rows
            pose[rows], vel[rows], true[rows] = self.world.observe()
        for row, link in self.links.items():
            pose[row] = link.pose()
            vel[row] = link.velocity()
        return pose, vel, true

    def command(self, v: np.ndarray, omega: np.ndarray) -> None:
        if self._all_simulated:
            self.world.command_all(v, omega)
            return
        if len(self.sim_rows):
            self.world.command_all(v[self.sim_rows], omega[self.sim_rows])
        for row, link in self.links.items():
            link.command(float(v[row]), float(omega[row]))

    def advance(self, period: float) -> None:
        """Advance the embedded world by one tick."""
        self.world.step(period)

    def lost_links(self) -> list[int]:
        return [row for row, link in self.links.items() if not link.healthy()]

    def close(self) -> None:
        zero = np.zeros(self.n)
        try:
            self.command(zero, zero)
        finally:
            for link in self.links.values():
                link.close()
