"""Feasibility of the paper's typical move for a design: joint speeds and a torque estimate.

The joint rates are exact (:mod:`h4_kinematics.rates`); the torques come from a lumped
rigid-body estimate for sizing, stated in ``doc/kinematics.md`` (The design report). Run
``python -m h4_kinematics.design_report config/h4.yaml`` to print the figures.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import yaml

from . import paper
from .errors import GeometryError
from .geometry import H4Geometry
from .inverse import inverse_batch
from .jacobian import jacobians_batch
from .rates import acceleration_bias, joint_accelerations, joint_rates
from .time_law import quintic
from .types import Pose

__all__ = [
    "TYPICAL_END",
    "TYPICAL_START",
    "LumpedDynamics",
    "MoveReport",
    "main",
    "typical_move",
]

TYPICAL_START = np.array(paper.TYPICAL_START)
"""Start pose of the paper's typical move (m, rad), :data:`h4_kinematics.paper.TYPICAL_START`."""
TYPICAL_END = np.array(paper.TYPICAL_TARGET)
"""End pose of the paper's typical move (m, rad), :data:`h4_kinematics.paper.TYPICAL_TARGET`."""
TYPICAL_DURATION = paper.TYPICAL_DURATION
"""Duration of the paper's typical move (s)."""


class LumpedDynamics(NamedTuple):
    """Parameters of the lumped torque estimate (the ``dynamics:`` section).

    Attributes:
        arm_inertia: arm + rotor inertia about the motor axis (kg m^2).
        arm_mass: arm mass (kg).
        arm_com: motor axis to arm centre of mass (m).
        forearm_mass: forearm mass per chain (kg).
        nacelle_mass: translating nacelle mass (kg).
        theta_inertia: inertia about z seen by theta (kg m^2).
        gravity: gravitational acceleration (m/s^2).
    """

    arm_inertia: float
    arm_mass: float
    arm_com: float
    forearm_mass: float
    nacelle_mass: float
    theta_inertia: float
    gravity: float

    @classmethod
    def from_mapping(cls, section: Mapping[str, Any]) -> LumpedDynamics:
        """Read the needed keys of a ``dynamics:`` section.

        Args:
            section: the parsed section.

        Returns:
            The parameters.

        Raises:
            GeometryError: a key is missing or not a finite non-negative number.
        """
        values = {}
        for key in cls._fields:
            try:
                value = float(section[key])
            except (KeyError, TypeError, ValueError):
                msg = f"'dynamics.{key}' is missing or not a number"
                raise GeometryError(msg) from None
            if not (math.isfinite(value) and value >= 0.0):
                msg = f"'dynamics.{key}' must be finite and non-negative, got {value}"
                raise GeometryError(msg)
            values[key] = value
        return cls(**values)


class MoveReport(NamedTuple):
    """Peaks of the typical move.

    Attributes:
        peak_speed: largest ``|qdot_i|`` over the move and the joints (rad/s).
        peak_torque: largest ``|tau_i|`` of the lumped estimate (N m).
        torque_parts: peaks of the arm inertia, arm gravity and nacelle terms (N m).
        peak_cartesian_speed: largest nacelle point speed (m/s).
        peak_cartesian_acceleration: largest nacelle point acceleration (m/s^2).
        worst_condition_is_finite: every sample had invertible Jacobians.
    """

    peak_speed: float
    peak_torque: float
    torque_parts: tuple[float, float, float]
    peak_cartesian_speed: float
    peak_cartesian_acceleration: float
    worst_condition_is_finite: bool


def typical_move(
    geometry: H4Geometry,
    dynamics: LumpedDynamics,
    start: Pose = TYPICAL_START,
    end: Pose = TYPICAL_END,
    duration: float = TYPICAL_DURATION,
    dt: float = 1e-4,
) -> MoveReport:
    """Joint speeds and lumped torques along a Cartesian quintic move.

    Args:
        geometry: the robot design.
        dynamics: the lumped parameters.
        start: start pose (m, rad).
        end: end pose (m, rad).
        duration: move time (s).
        dt: sampling step (s).

    Returns:
        The peaks.

    Raises:
        ValueError: part of the path is unreachable.
    """
    t = np.arange(0.0, duration + 0.5 * dt, dt)
    tau = t / duration
    s, s1, s2 = quintic(tau)
    sd = s1 / duration
    sdd = s2 / duration**2
    delta = np.asarray(end) - np.asarray(start)
    X = start + s[:, None] * delta
    Xd = sd[:, None] * delta
    Xdd = sdd[:, None] * delta
    Q, ok = inverse_batch(geometry, X)
    if not ok.all():
        msg = f"typical move leaves the workspace at t = {t[~ok][0]:.4f} s"
        raise ValueError(msg)
    Jx, Jq = jacobians_batch(geometry, X, Q)
    qd = joint_rates(Jx, Jq, Xd)
    qdd = joint_accelerations(Jx, Jq, Xdd, acceleration_bias(geometry, X, Q, Xd, qd))
    d = dynamics
    ell = geometry.arm_length
    inertia = d.arm_inertia + 0.5 * d.forearm_mass * ell**2
    tau_inertia = inertia * qdd
    tau_gravity = -(d.arm_mass * d.arm_com + 0.5 * d.forearm_mass * ell) * d.gravity * np.cos(Q)
    mass = d.nacelle_mass + 2.0 * d.forearm_mass
    F = np.empty_like(X)
    F[:, :3] = mass * Xdd[:, :3]
    F[:, 2] += mass * d.gravity
    F[:, 3] = d.theta_inertia * Xdd[:, 3]
    y = np.linalg.solve(np.transpose(Jx, (0, 2, 1)), F[:, :, None])[:, :, 0]
    tau_nacelle = Jq * y
    total = tau_inertia + tau_gravity + tau_nacelle
    return MoveReport(
        float(np.max(np.abs(qd))),
        float(np.max(np.abs(total))),
        (
            float(np.max(np.abs(tau_inertia))),
            float(np.max(np.abs(tau_gravity))),
            float(np.max(np.abs(tau_nacelle))),
        ),
        float(np.max(np.linalg.norm(Xd[:, :3], axis=1))),
        float(np.max(np.linalg.norm(Xdd[:, :3], axis=1))),
        bool(np.all(np.isfinite(total))),
    )


def _read(path: Path) -> tuple[H4Geometry, LumpedDynamics, Mapping[str, Any]]:
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    geometry = H4Geometry.from_mapping(data)
    dynamics = LumpedDynamics.from_mapping(data.get("dynamics", {}))
    return geometry, dynamics, data.get("motors", {})


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: print the typical-move peaks against the motor limits.

    Args:
        argv: ``[config]`` (default ``config/h4.yaml``).

    Returns:
        Exit status 0.
    """
    parser = argparse.ArgumentParser(description="H4 typical move: joint speed and torque")
    parser.add_argument("config", nargs="?", default="config/h4.yaml", type=Path)
    args = parser.parse_args(argv)
    geometry, dynamics, motors = _read(args.config)
    r = typical_move(geometry, dynamics)
    speed_limit = float(motors.get("peak_speed", 4.8 * math.pi))
    torque_limit = float(motors.get("peak_torque", 15.0))
    print(
        f"nacelle peak speed {r.peak_cartesian_speed:.3f} m/s, "
        f"peak acceleration {r.peak_cartesian_acceleration:.2f} m/s^2 "
        f"({r.peak_cartesian_acceleration / 9.81:.2f} g)"
    )
    print(
        f"peak joint speed {r.peak_speed:.3f} rad/s = {r.peak_speed / (2 * math.pi):.3f} rev/s"
        f" ({100 * r.peak_speed / speed_limit:.0f} % of {speed_limit:.3f} rad/s)"
    )
    print(
        f"peak torque (lumped) {r.peak_torque:.2f} N m "
        f"({100 * r.peak_torque / torque_limit:.0f} % of {torque_limit:.1f} N m); "
        f"parts: arm inertia {r.torque_parts[0]:.2f}, arm gravity {r.torque_parts[1]:.2f}, "
        f"nacelle {r.torque_parts[2]:.2f} N m"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
