"""Workspace of the H4: reachable set and conditioning maps (the analogue of paper Figure 11).

:func:`cube_report` checks the specified 300 mm cube; :func:`main` writes the figures::

    python -m h4_kinematics.workspace config/h4.yaml src/h4_kinematics/doc
"""

from __future__ import annotations

import argparse
import itertools
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Literal, NamedTuple

import numpy as np

from .geometry import H4Geometry
from .inverse import inverse_batch
from .jacobian import condition_batch, jacobians_batch
from .types import BoolArray, FloatArray, PoseBatch

__all__ = [
    "CubeReport",
    "WorkspaceSlice",
    "cube_grid",
    "cube_report",
    "main",
    "pose_map",
    "slice_map",
    "write_figures",
]

Plane = Literal["xy", "xz", "yz"]
_AXES = {"xy": (0, 1, 2), "xz": (0, 2, 1), "yz": (1, 2, 0)}


class WorkspaceSlice(NamedTuple):
    """A planar section of the workspace at fixed theta.

    Attributes:
        plane: ``"xy"``, ``"xz"`` or ``"yz"``.
        u: (n,) coordinates along the first axis of the plane (m).
        v: (m,) coordinates along the second axis (m).
        offset: coordinate of the plane along the third axis (m).
        theta: nacelle angle of the slice (rad).
        reachable: (m, n) mask of reachable poses.
        condition: (m, n) scaled condition numbers (dimensionless, NaN where unreachable).
    """

    plane: str
    u: FloatArray
    v: FloatArray
    offset: float
    theta: float
    reachable: BoolArray
    condition: FloatArray


class CubeReport(NamedTuple):
    """Check of the specified workspace cube over ``|theta| <= theta_limit``.

    Attributes:
        reachable: every sampled pose of the cube is reachable.
        worst_condition: largest scaled condition number over the samples (dimensionless).
        worst_pose: (4,) pose where it occurs (m, rad).
        margin: largest growth of the cube half-size that stays reachable (m).
        joint_min: (4,) smallest joint angle met over the cube (rad).
        joint_max: (4,) largest joint angle met over the cube (rad).
        samples: number of poses checked.
    """

    reachable: bool
    worst_condition: float
    worst_pose: FloatArray
    margin: float
    joint_min: FloatArray
    joint_max: FloatArray
    samples: int


def pose_map(geometry: H4Geometry, X: PoseBatch) -> tuple[BoolArray, FloatArray]:
    """Reachability and scaled condition number of N poses.

    Args:
        geometry: the robot design.
        X: (N, 4) poses (m, rad).

    Returns:
        (N,) reachable mask and (N,) condition numbers (NaN where unreachable).
    """
    Q, ok = inverse_batch(geometry, X)
    cond = np.full(X.shape[0], np.nan)
    if np.any(ok):
        Jx, Jq = jacobians_batch(geometry, X[ok], Q[ok])
        cond[ok] = condition_batch(geometry, Jx, Jq)
    return ok, cond


def slice_map(
    geometry: H4Geometry,
    plane: Plane = "xz",
    theta: float = 0.0,
    half_extent: float = 0.5,
    n: int = 201,
) -> WorkspaceSlice:
    """Reachable set and conditioning on a planar grid through the workspace centre.

    Args:
        geometry: the robot design.
        plane: ``"xy"`` (at the centre's z), ``"xz"`` (at the centre's y) or ``"yz"``.
        theta: nacelle angle of the slice (rad).
        half_extent: half width of the square grid around the centre (m).
        n: grid points per side.

    Returns:
        The slice.
    """
    iu, iv, iw = _AXES[plane]
    c = geometry.center
    u = np.linspace(c[iu] - half_extent, c[iu] + half_extent, n)
    v = np.linspace(c[iv] - half_extent, c[iv] + half_extent, n)
    U, V = np.meshgrid(u, v)
    X = np.empty((U.size, 4))
    X[:, iu] = U.ravel()
    X[:, iv] = V.ravel()
    X[:, iw] = c[iw]
    X[:, 3] = theta
    ok, cond = pose_map(geometry, X)
    return WorkspaceSlice(
        plane, u, v, float(c[iw]), theta, ok.reshape(U.shape), cond.reshape(U.shape)
    )


def cube_grid(geometry: H4Geometry, n: int = 13, n_theta: int = 7, grow: float = 0.0) -> PoseBatch:
    """Grid of poses filling the workspace cube (faces included) times the theta range.

    Args:
        geometry: the robot design.
        n: points per cube edge.
        n_theta: theta samples in ``[-theta_limit, theta_limit]``.
        grow: added to the cube half-size (m).

    Returns:
        (n^3 * n_theta, 4) poses (m, rad).
    """
    h = geometry.cube_half_size + grow
    c = geometry.center
    axes = [np.linspace(c[k] - h, c[k] + h, n) for k in range(3)]
    thetas = np.linspace(-geometry.theta_limit, geometry.theta_limit, n_theta)
    return np.array(list(itertools.product(*axes, thetas)))


def cube_report(geometry: H4Geometry, n: int = 21, n_theta: int = 13) -> CubeReport:
    """Check the specified cube: reachability, worst conditioning, margin and joint range.

    The margin is found by bisection (0.1 mm) on the growth of the cube half-size, sampling
    the grown cube with the same grid.

    Args:
        geometry: the robot design.
        n: points per cube edge.
        n_theta: theta samples.

    Returns:
        The report.
    """
    X = cube_grid(geometry, n, n_theta)
    Q, ok = inverse_batch(geometry, X)
    cond = np.full(X.shape[0], np.inf)
    if np.any(ok):
        Jx, Jq = jacobians_batch(geometry, X[ok], Q[ok])
        cond[ok] = condition_batch(geometry, Jx, Jq)
    worst = int(np.argmax(cond))
    lo, hi = 0.0, 0.0
    if ok.all():
        hi = geometry.cube_half_size
        while hi - lo > 1e-4:
            mid = 0.5 * (lo + hi)
            _, ok_grown = inverse_batch(geometry, cube_grid(geometry, n, n_theta, mid))
            lo, hi = (mid, hi) if ok_grown.all() else (lo, mid)
    return CubeReport(
        bool(ok.all()),
        float(cond[worst]),
        X[worst],
        lo,
        np.nanmin(Q, axis=0),
        np.nanmax(Q, axis=0),
        X.shape[0],
    )


def _plot_theta(geometry: H4Geometry, theta: float, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    h = geometry.cube_half_size
    limit = geometry.condition_limit
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.8), constrained_layout=True)
    image = None
    planes: tuple[Plane, ...] = ("xy", "xz", "yz")
    for ax, plane in zip(axes, planes, strict=True):
        s = slice_map(geometry, plane, theta)
        iu, iv, _ = _AXES[plane]
        cond = np.where(s.reachable, s.condition, np.nan)
        image = ax.pcolormesh(
            s.u * 1e3,
            s.v * 1e3,
            np.minimum(cond, 3 * limit),
            shading="auto",
            cmap="viridis_r",
            vmin=1.0,
            vmax=3 * limit,
        )
        ax.contour(
            s.u * 1e3,
            s.v * 1e3,
            s.reachable.astype(float),
            levels=[0.5],
            colors="k",
            linewidths=1.0,
        )
        ax.contour(
            s.u * 1e3,
            s.v * 1e3,
            np.nan_to_num(cond, nan=1e9),
            levels=[limit],
            colors="w",
            linewidths=1.0,
            linestyles="--",
        )
        cu, cv = geometry.center[iu] * 1e3, geometry.center[iv] * 1e3
        ax.add_patch(
            Rectangle(
                (cu - h * 1e3, cv - h * 1e3), 2 * h * 1e3, 2 * h * 1e3, fill=False, ec="r", lw=1.5
            )
        )
        names = "xyz"
        third = names[3 - iu - iv]
        ax.set_title(f"{plane} plane at {third} = {s.offset * 1e3:.0f} mm")
        ax.set_xlabel(f"{names[iu]} (mm)")
        ax.set_ylabel(f"{names[iv]} (mm)")
        ax.set_aspect("equal")
    assert image is not None
    fig.colorbar(image, ax=axes, label="cond(diag(1, 1, 1, lc) J)")
    fig.suptitle(
        f"H4 workspace, theta = {math.degrees(theta):+.0f} deg: reachable set (black), "
        f"cond = {limit:g} (white dashed), 300 mm cube (red)"
    )
    fig.savefig(path, dpi=90)
    plt.close(fig)


def write_figures(
    geometry: H4Geometry, out_dir: Path, thetas_deg: Sequence[float] = (-45.0, 0.0, 45.0)
) -> list[Path]:
    """Write one PNG per theta with the xy, xz and yz slices through the centre.

    Args:
        geometry: the robot design.
        out_dir: directory of the figures (created if needed).
        thetas_deg: nacelle angles of the slices (deg).

    Returns:
        The paths written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for t in thetas_deg:
        sign = "m" if t < 0 else "p" if t > 0 else ""
        path = out_dir / f"workspace_theta_{sign}{abs(t):.0f}.png"
        _plot_theta(geometry, math.radians(t), path)
        paths.append(path)
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: print the cube report and write the workspace figures.

    Args:
        argv: ``[config, out_dir]`` (defaults: ``config/h4.yaml``, ``src/h4_kinematics/doc``).

    Returns:
        Exit status 0.
    """
    parser = argparse.ArgumentParser(description="H4 workspace maps and cube check")
    parser.add_argument("config", nargs="?", default="config/h4.yaml", type=Path)
    parser.add_argument("out_dir", nargs="?", default="src/h4_kinematics/doc", type=Path)
    args = parser.parse_args(argv)
    geometry = H4Geometry.from_yaml(args.config)
    report = cube_report(geometry)
    print(f"cube reachable: {report.reachable} ({report.samples} poses)")
    print(f"margin: {report.margin * 1e3:.1f} mm on every side")
    print(
        f"worst condition: {report.worst_condition:.3f} at {np.round(report.worst_pose, 4)}"
        f" (lc = {geometry.characteristic_length} m, limit {geometry.condition_limit})"
    )
    print(
        f"joint range (deg): min {np.round(np.degrees(report.joint_min), 1)}, "
        f"max {np.round(np.degrees(report.joint_max), 1)}"
    )
    for path in write_figures(geometry, args.out_dir):
        print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
