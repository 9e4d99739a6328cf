"""The H4 design: its geometric parameters and the workspace specification.

:class:`H4Geometry` is read once from ``config/h4.yaml`` by :meth:`H4Geometry.from_yaml`,
which validates every value and names the key and the problem. The frames and the symbols
(P_i, u_i, alpha_i, B_i, C_j, A_i): ``doc/kinematics.md`` (Conventions).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import GeometryError
from .types import FloatArray

__all__ = ["H4Geometry"]

_AXIS_TOLERANCE = 1e-9


def _readonly(array: FloatArray) -> FloatArray:
    array.setflags(write=False)
    return array


def _section(data: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    if name not in data:
        msg = f"missing section '{name}'"
        raise GeometryError(msg)
    section = data[name]
    if not isinstance(section, Mapping):
        msg = f"section '{name}' must be a mapping, got {type(section).__name__}"
        raise GeometryError(msg)
    return section


def _array(
    section: Mapping[str, Any], prefix: str, key: str, shape: tuple[int, ...], unit: str
) -> FloatArray:
    name = f"{prefix}.{key}"
    if key not in section:
        msg = f"missing key '{name}' (shape {shape}, {unit})"
        raise GeometryError(msg)
    try:
        value = np.array(section[key], dtype=np.float64)
    except (TypeError, ValueError):
        msg = f"'{name}' must be numbers ({unit}), got {section[key]!r}"
        raise GeometryError(msg) from None
    if value.shape != shape:
        msg = f"'{name}' has shape {value.shape}, expected {shape} ({unit})"
        raise GeometryError(msg)
    if not np.all(np.isfinite(value)):
        msg = f"'{name}' contains a NaN or infinite value: {value.tolist()} ({unit})"
        raise GeometryError(msg)
    return value


def _scalar(
    section: Mapping[str, Any], prefix: str, key: str, unit: str, positive: bool = True
) -> float:
    value = float(_array(section, prefix, key, (), unit))
    if positive and value <= 0.0:
        msg = f"'{prefix}.{key}' must be positive, got {value} {unit}"
        raise GeometryError(msg)
    return value


@dataclass(frozen=True, eq=False)
class H4Geometry:
    """Geometric design of an H4 robot and its specified workspace (SI units, chains 1..4).

    Attributes:
        motor_points: (4, 3) motor points P_i on the motor axes (m).
        motor_axes: (4, 3) unit motor axes u_i, ``(-sin alpha_i, cos alpha_i, 0)``.
        azimuths: (4,) arm azimuths alpha_i (rad).
        arm_length: arm length l, motor axis to elbow centre (m).
        forearm_length: forearm (parallelogram) length L, elbow to nacelle joint (m).
        bar_joints: (2, 3) bar joint offsets DC_1, DC_2 from D at theta = 0 (m).
        attachments: (4, 3) offsets C_jA_i of the forearm ends on the lateral parts (m).
        chain_bar: (4,) integers 0 or 1, the bar joint each chain hangs from.
        branches: (4,) integers -1 or +1, the sign before acos in the inverse model.
        gear_ratio: nacelle to tool gear ratio (tool angle = gear_ratio * theta), 4 for H4.
        center: (3,) workspace centre (m).
        cube_half_size: half edge of the specified workspace cube (m).
        theta_limit: specified nacelle angle range ``|theta| <= theta_limit`` (rad).
        characteristic_length: length that scales theta in the condition number (m).
        condition_limit: bound on the scaled condition number of J (dimensionless).
    """

    motor_points: FloatArray
    motor_axes: FloatArray
    azimuths: FloatArray
    arm_length: float
    forearm_length: float
    bar_joints: FloatArray
    attachments: FloatArray
    chain_bar: np.ndarray
    branches: np.ndarray
    gear_ratio: float
    center: FloatArray
    cube_half_size: float
    theta_limit: float
    characteristic_length: float
    condition_limit: float

    @property
    def arm_directions(self) -> FloatArray:
        """(4, 3) unit arm directions at q = 0, ``(cos alpha_i, sin alpha_i, 0)``."""
        return np.stack([np.cos(self.azimuths), np.sin(self.azimuths), np.zeros(4)], axis=1)

    @property
    def chain_bar_joints(self) -> FloatArray:
        """(4, 3) bar joint offset DC_j of each chain at theta = 0 (m)."""
        result: FloatArray = self.bar_joints[self.chain_bar]
        return result

    @property
    def chain_offsets(self) -> FloatArray:
        """(4, 3) the part of ``P_i A_i`` that does not depend on the pose (m).

        ``P_i A_i = D + Rz(theta) DC_j + C_jA_i - P_i``; the bar turns in the x-y plane, so
        this is ``C_jA_i - P_i`` plus the height of ``DC_j``; the pose adds ``D`` and the
        horizontal part of ``Rz(theta) DC_j``.
        """
        h = self.attachments - self.motor_points
        h[:, 2] += self.chain_bar_joints[:, 2]
        return h

    @property
    def center_pose(self) -> FloatArray:
        """(4,) pose ``[x, y, z, theta]`` at the workspace centre with theta = 0 (m, rad)."""
        return np.array([*self.center, 0.0])

    @classmethod
    def from_yaml(cls, path: str | Path) -> H4Geometry:
        """Read and validate the ``geometry:`` and ``workspace:`` sections of a design file.

        Args:
            path: path of a YAML file following the ``config/h4.yaml`` schema.

        Returns:
            The validated geometry.

        Raises:
            GeometryError: the file is unreadable, or a key is missing or has a bad value;
                the message names the key and the problem.
        """
        try:
            text = Path(path).read_text(encoding="utf-8")
        except OSError as err:
            msg = f"cannot read design file {path}: {err.strerror}"
            raise GeometryError(msg) from None
        try:
            data = yaml.safe_load(text)
        except yaml.YAMLError as err:
            msg = f"design file {path} is not valid YAML: {err}"
            raise GeometryError(msg) from None
        if not isinstance(data, Mapping):
            msg = f"design file {path} must hold a mapping of sections"
            raise GeometryError(msg)
        return cls.from_mapping(data)

    @classmethod
    def from_mapping(cls, data: Mapping[str, Any]) -> H4Geometry:
        """Validate a parsed design (the mapping of sections) and build the geometry.

        Args:
            data: mapping with ``geometry`` and ``workspace`` sections.

        Returns:
            The validated geometry.

        Raises:
            GeometryError: a key is missing or has a bad value.
        """
        geo = _section(data, "geometry")
        wsp = _section(data, "workspace")
        g = "geometry"
        motor_points = _array(geo, g, "motor_points", (4, 3), "m")
        motor_axes = _array(geo, g, "motor_axes", (4, 3), "unit vectors")
        azimuths = _array(geo, g, "azimuths", (4,), "rad")
        arm_length = _scalar(geo, g, "arm_length", "m")
        forearm_length = _scalar(geo, g, "forearm_length", "m")
        bar_joints = _array(geo, g, "bar_joints", (2, 3), "m")
        attachments = _array(geo, g, "attachments", (4, 3), "m")
        chain_bar_f = _array(geo, g, "chain_bar", (4,), "0 or 1")
        branches_f = _array(geo, g, "branches", (4,), "-1 or +1")
        gear_ratio = _scalar(geo, g, "gear_ratio", "dimensionless")

        for i in range(4):
            axis = motor_axes[i]
            norm = float(np.linalg.norm(axis))
            if abs(norm - 1.0) > _AXIS_TOLERANCE:
                msg = (
                    f"'geometry.motor_axes[{i}]' = {axis.tolist()} is not a unit vector "
                    f"(norm {norm:.9f})"
                )
                raise GeometryError(msg)
            a = azimuths[i]
            expected = np.array([-math.sin(a), math.cos(a), 0.0])
            if np.max(np.abs(axis - expected)) > 1e-6:
                msg = (
                    f"'geometry.motor_axes[{i}]' = {axis.tolist()} is not consistent with "
                    f"'geometry.azimuths[{i}]' = {a} rad: expected "
                    f"{np.round(expected, 9).tolist()} (q positive = arm down)"
                )
                raise GeometryError(msg)
        if not np.all(np.isin(chain_bar_f, (0.0, 1.0))):
            msg = f"'geometry.chain_bar' must hold 0 or 1, got {chain_bar_f.tolist()}"
            raise GeometryError(msg)
        if int(np.count_nonzero(chain_bar_f == 0.0)) != 2:
            msg = (
                f"'geometry.chain_bar' = {chain_bar_f.tolist()} must hang exactly two chains "
                "from each bar joint (the H4 architecture)"
            )
            raise GeometryError(msg)
        if not np.all(np.isin(branches_f, (-1.0, 1.0))):
            msg = f"'geometry.branches' must hold -1 or +1, got {branches_f.tolist()}"
            raise GeometryError(msg)
        span = float(np.hypot(*(bar_joints[0, :2] - bar_joints[1, :2])))
        if span <= 1e-6:
            msg = (
                f"'geometry.bar_joints' DC_1 and DC_2 must differ horizontally, "
                f"horizontal distance {span} m"
            )
            raise GeometryError(msg)

        w = "workspace"
        center = _array(wsp, w, "center", (3,), "m")
        cube_half_size = _scalar(wsp, w, "cube_half_size", "m")
        theta_limit = _scalar(wsp, w, "theta_limit", "rad")
        characteristic_length = _scalar(wsp, w, "characteristic_length", "m")
        condition_limit = _scalar(wsp, w, "condition_limit", "dimensionless")
        if condition_limit < 1.0:
            msg = f"'workspace.condition_limit' must be >= 1, got {condition_limit}"
            raise GeometryError(msg)
        if theta_limit >= math.pi:
            msg = f"'workspace.theta_limit' must be below pi, got {theta_limit} rad"
            raise GeometryError(msg)

        return cls(
            motor_points=_readonly(motor_points),
            motor_axes=_readonly(motor_axes),
            azimuths=_readonly(azimuths),
            arm_length=arm_length,
            forearm_length=forearm_length,
            bar_joints=_readonly(bar_joints),
            attachments=_readonly(attachments),
            chain_bar=_readonly(chain_bar_f.astype(np.int64)),
            branches=_readonly(branches_f.astype(np.int64)),
            gear_ratio=gear_ratio,
            center=_readonly(center),
            cube_half_size=cube_half_size,
            theta_limit=theta_limit,
            characteristic_length=characteristic_length,
            condition_limit=condition_limit,
        )
