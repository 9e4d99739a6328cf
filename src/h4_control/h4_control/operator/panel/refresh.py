"""The panel's slow refreshes: the recorder's status and the controller's parameters.

:meth:`PanelRefresh.step` runs in the panel node's worker thread (it waits on responses):
it asks the recorder whether it records, and reads the controller's run-time parameters
while a page is open (names and descriptions once per controller), into the frames
(:class:`~h4_control.operator.panel.frames.PanelFrames`). More: ``doc/operator.md``
(The panel node).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from h4_control.operator.panel.frames import plain

if TYPE_CHECKING:
    from h4_control.operator.panel.actions import PanelCalls
    from h4_control.operator.panel.frames import PanelFrames

__all__ = ["PanelRefresh"]


class PanelRefresh:
    """The recorder's status and the controller's parameters, read through ``calls``."""

    def __init__(self, calls: PanelCalls, frames: PanelFrames) -> None:
        self._calls = calls
        self._frames = frames
        self._names: list[str] = []  # the controller's run-time parameters ([]: ask again)
        self._descriptions: dict[str, str] = {}

    def step(self) -> None:
        """One refresh (OperatorError: a service did not answer)."""
        reason = self._calls.recording_unavailable()
        if reason is None:
            status = self._calls.record('status', '')
            self._frames.recording = {
                'available': True,
                'recording': bool(status.success),
                'message': status.message,
            }
        else:
            self._frames.recording = {'available': False, 'message': reason}
        if not self._frames.controller_up():
            self._names = []  # a controller that comes back is asked afresh
            return
        if self._frames.params_due(time.monotonic()):
            self._read_params()

    def _read_params(self) -> None:
        """Read the controller's run-time parameters (names and descriptions once)."""
        if not self._names:
            runtime = self._calls.runtime_parameters()
            self._descriptions = dict(runtime)
            self._names = [name for name, _description in runtime]
        values = self._calls.parameter_values(self._names)
        params = [
            {
                'name': n,
                'value': plain(value),
                'kind': kind,
                'description': self._descriptions.get(n, ''),
            }
            for n, (value, kind) in zip(self._names, values, strict=True)
        ]
        self._frames.set_params(params)
