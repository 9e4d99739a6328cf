"""The shared constants against the generated h4_interfaces messages, and the state record."""

from __future__ import annotations

import pytest

from h4_control.interfaces import (
    LOOP_STATS_FIGURES,
    STATE_ROW_NAMES,
    STATE_ROWS,
    DriveStatus,
    Mode,
    Space,
)

msg = pytest.importorskip("h4_interfaces.msg")
srv = pytest.importorskip("h4_interfaces.srv")


def _constants(cls: type, prefix: str) -> dict[str, int]:
    return {k[len(prefix) :]: getattr(cls, k) for k in dir(cls) if k.startswith(prefix)}


@pytest.mark.parametrize(
    ("enum", "generated", "prefix"),
    [
        (Mode, lambda: msg.ControllerState, "MODE_"),
        (DriveStatus, lambda: msg.EncoderCounts, "STATUS_"),
        (Space, lambda: srv.Move.Request, "SPACE_"),
    ],
)
def test_each_value_is_the_generated_constant(enum, generated, prefix):
    expected = _constants(generated(), prefix)
    assert expected, f"no {prefix}* constants found"
    assert {m.name: int(m.value) for m in enum} == expected


def test_the_state_rows_are_the_float_vectors_of_controller_state():
    fields = msg.ControllerState.get_fields_and_field_types()
    vectors = tuple(name for name, kind in fields.items() if kind == "double[4]")
    assert vectors == STATE_ROW_NAMES
    # Contiguous in the message: the (7, 4) block is one run of 28 doubles on the wire.
    names = list(fields)
    first = names.index(STATE_ROW_NAMES[0])
    assert tuple(names[first : first + len(STATE_ROWS)]) == STATE_ROW_NAMES


def test_every_row_has_a_unit_and_a_meaning():
    for row in STATE_ROWS:
        assert row.unit
        assert row.meaning
    assert len(set(STATE_ROW_NAMES)) == len(STATE_ROWS)


def test_the_kernel_rows_are_the_state_rows():
    from h4_control.control import core_kernels as ck

    assert len(STATE_ROWS) == ck.SNAPSHOT_ROWS
    rows = (
        ck.Q_ROW,
        ck.Q_DESIRED_ROW,
        ck.QD_ROW,
        ck.QD_DESIRED_ROW,
        ck.X_ROW,
        ck.X_DESIRED_ROW,
        ck.VOLTAGE_ROW,
    )
    assert rows == tuple(STATE_ROW_NAMES.index(n) for n in STATE_ROW_NAMES)


def test_loop_stats_figures_are_the_messages_float_fields_after_its_counts():
    fields = msg.LoopStats.get_fields_and_field_types()
    names = list(fields)
    first = names.index("overruns") + 1
    assert tuple(names[first : first + len(LOOP_STATS_FIGURES)]) == LOOP_STATS_FIGURES
    assert {fields[k] for k in LOOP_STATS_FIGURES} == {"double"}
