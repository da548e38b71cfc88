"""The simulator as a live robot: ``selfdrive run --source sim --chassis sim``.

The ``sim`` source renders the scenario's camera in simulated time (the run loop paces it to
the wall clock); the ``sim`` chassis hands its commands to the robot of the newest ``sim``
source opened in this process, so the two URIs form one simulated robot.
"""

from __future__ import annotations

import threading

from selfdrive.errors import ChassisError
from selfdrive.io.base import ChassisBase
from selfdrive.sim.runner import SimSession
from selfdrive.sim.scenario import load_scenario
from selfdrive.types import Twist

_lock = threading.Lock()
_current: SimSession | None = None


def open_live_session(scenario: str, seed: int = 0) -> SimSession:
    """A simulator session for ``scenario`` that the ``sim`` chassis will drive."""
    global _current
    sc = load_scenario(scenario)
    session = SimSession(sc, sc.build_world(), seed)
    with _lock:
        _current = session
    return session


def current_session() -> SimSession | None:
    with _lock:
        return _current


class SimChassis(ChassisBase):
    """Commands for the simulated robot of the ``sim`` source (opened before or after this)."""

    def __init__(self) -> None:
        self.closed = False

    def send(self, cmd: Twist) -> None:
        if self.closed:
            raise ChassisError("The 'sim' chassis is closed; open it again to drive.")
        session = current_session()
        if session is not None:
            session.send(cmd)

    def close(self) -> None:
        session = current_session()
        if session is not None and not self.closed:
            session.send(Twist())
        self.closed = True
