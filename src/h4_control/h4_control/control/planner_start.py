"""A planning process started in the background, so that the services come up at once.

:class:`StartingPlanner` is the mailbox process's planner: a
:class:`~h4_control.control.planner_process.PlannerProcess` that a thread starts while the services
already answer; a plan asked for before the child is ready waits for it (at most
:data:`STARTUP_TIMEOUT`). See ``doc/planning.md`` (The planning process).
"""

from __future__ import annotations

import threading
from typing import Any

from h4_control.control.planner_process import Planner, PlannerProcess, PlanningContext
from h4_control.errors import PlanningError

__all__ = ["STARTUP_TIMEOUT", "StartingPlanner"]

STARTUP_TIMEOUT = 60.0
"""Longest wait for the planning process to start (s)."""


class StartingPlanner(Planner):
    """A :class:`~.planning.PlannerProcess` started in the background.

    The services come up at once; a plan asked for before the child is ready waits for it.
    """

    def __init__(self, context: PlanningContext) -> None:
        super().__init__(context)
        self._ready = threading.Event()
        self._child: PlannerProcess | None = None
        self._error = ''
        threading.Thread(target=self._start, name='planner-start', daemon=True).start()

    def _start(self) -> None:
        try:
            self._child = PlannerProcess(self.context)
        except Exception as err:
            self._error = f'{type(err).__name__}: {err}'
        finally:
            self._ready.set()

    def _started(self) -> PlannerProcess:
        self._ready.wait(STARTUP_TIMEOUT)
        if self._child is None:
            why = self._error or f'not started within {STARTUP_TIMEOUT:g} s'
            msg = f'the planning process is not available: {why}'
            raise PlanningError(msg)
        return self._child

    def _plan(self, name: str, *args: Any, **kwargs: Any) -> Any:
        return self._started()._plan(name, *args, **kwargs)

    def describe(self) -> str:
        """Where the planning runs, for the log."""
        return self._started().describe()

    def close(self) -> None:
        """End the child once it has started."""
        self._ready.wait(STARTUP_TIMEOUT)
        if self._child is not None:
            self._child.close()
