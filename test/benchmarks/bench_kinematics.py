"""Benchmark of h4_kinematics: batch IK throughput, single-pose IK and FK call times.

Prints figures next to the goals (batch IK >= 1,000,000 poses/s; single inverse <= 20 us;
forward from the previous 1 kHz sample <= 60 us with <= 3 iterations to 1e-9 m). Correctness
is checked against reference computations before anything is timed.

    python test/benchmarks/bench_kinematics.py [config/h4.yaml] [--json PATH]
"""

from __future__ import annotations

import sys
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "src" / "h4_kinematics"))

from report_figures import Figures, json_option  # noqa: E402

from h4_kinematics import H4Geometry, H4Kinematics  # noqa: E402
from h4_kinematics.design_report import TYPICAL_DURATION, TYPICAL_END, TYPICAL_START  # noqa: E402
from h4_kinematics.workspace import cube_grid  # noqa: E402


def best_time(stmt, number: int, repeat: int = 7) -> float:
    """Best time per call over `repeat` runs of `number` calls (s)."""
    return min(timeit.repeat(stmt, number=number, repeat=repeat)) / number


def typical_move(rate: float = 1000.0) -> np.ndarray:
    """Poses of the paper's typical move (quintic, 150 ms) sampled at `rate` (Hz)."""
    t = np.arange(0.0, TYPICAL_DURATION + 0.5 / rate, 1.0 / rate)
    tau = t / TYPICAL_DURATION
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    return TYPICAL_START + s[:, None] * (TYPICAL_END - TYPICAL_START)


def main() -> int:
    json_path, argv = json_option()
    figures = Figures("bench_kinematics")
    config = Path(argv[0]) if argv else ROOT / "config" / "h4.yaml"
    kin = H4Kinematics(H4Geometry.from_yaml(config))
    g = kin.geometry
    rng = np.random.default_rng(0)

    # --- correctness first -------------------------------------------------------------
    X = cube_grid(g, 9, 5)
    Q, ok = kin.inverse_batch(X)
    Q2, _ = kin.inverse_batch(X, form="tan_half")
    assert ok.all()
    assert np.max(np.abs(Q - Q2)) < 1e-9
    for x, q in zip(X[::97], Q[::97], strict=True):
        assert np.max(np.abs(kin.inverse(x) - q)) < 1e-12
        assert np.max(np.abs(kin.forward(q, g.center_pose) - x)) < 1e-9
    path = typical_move()
    Qp, _ = kin.inverse_batch(path)
    x_prev = path[0]
    iterations = []
    errors = []
    for x, q in zip(path[1:], Qp[1:], strict=True):
        res = kin.forward_newton(q, x_prev, tol=1e-9)
        iterations.append(res.iterations)
        errors.append(float(np.max(np.abs(res.x - x))))
        x_prev = res.x
    assert max(errors) < 1e-9, max(errors)
    print("correctness: batch == single == tan-half; fk(ik(x)) == x; checks passed")

    # --- batch IK ------------------------------------------------------------------------
    n = 200_000
    h = g.cube_half_size
    Xb = np.column_stack(
        [
            rng.uniform(-h, h, (n, 3)) + g.center,
            rng.uniform(-g.theta_limit, g.theta_limit, n),
        ]
    )
    t_batch = best_time(lambda: kin.inverse_batch(Xb), number=3, repeat=5)
    print(f"batch IK ({n} poses): {n / t_batch:,.0f} poses/s   (goal >= 1,000,000)")
    figures.add("batch inverse", n / t_batch, "poses/s", 1e6, ">=")

    # --- single inverse ------------------------------------------------------------------
    x1 = np.array([0.025, 0.075, -0.45, 0.2])
    t_inv = best_time(lambda: kin.inverse(x1), number=20_000)
    print(f"single inverse: {t_inv * 1e6:.2f} us/call   (goal <= 20 us)")
    figures.add("single inverse", t_inv * 1e6, "us", 20.0)

    # --- forward from the previous 1 kHz sample ------------------------------------------
    pairs = list(zip(Qp[1:], path[:-1], strict=True))

    def run_forward() -> None:
        for q, x0 in pairs:
            kin.forward(q, x0, tol=1e-9)

    t_fwd = best_time(run_forward, number=20) / len(pairs)
    it = np.array(iterations)
    hist = {int(k): int(v) for k, v in zip(*np.unique(it, return_counts=True), strict=True)}
    print(f"forward from previous 1 kHz sample: {t_fwd * 1e6:.2f} us/call   (goal <= 60 us)")
    figures.add("forward from the previous 1 kHz sample", t_fwd * 1e6, "us", 60.0)
    figures.add("Newton iterations per 1 kHz sample, max", float(it.max()), "", 3.0)
    print(
        f"Newton iterations per 1 kHz sample to 1e-9 m: max {it.max()}, mean {it.mean():.2f}"
        f", histogram {hist}"
        f"   (goal <= 3); max error {max(errors):.2e} m/rad"
    )

    # --- extras: 10 kHz plant rate and jacobian ------------------------------------------
    path10 = typical_move(10_000.0)
    Q10, _ = kin.inverse_batch(path10)
    it10 = [
        kin.forward_newton(q, x0).iterations for q, x0 in zip(Q10[1:], path10[:-1], strict=True)
    ]
    pairs10 = list(zip(Q10[1:], path10[:-1], strict=True))[::10]

    def run_forward10() -> None:
        for q, x0 in pairs10:
            kin.forward(q, x0)

    t_fwd10 = best_time(run_forward10, number=20) / len(pairs10)
    print(
        f"forward from previous 10 kHz sample (tol 1e-12): {t_fwd10 * 1e6:.2f} us/call, "
        f"iterations max {max(it10)}"
    )
    q1 = kin.inverse(x1)
    t_jac = best_time(lambda: kin.jacobian(x1, q1, check=False), number=20_000)
    t_jac_c = best_time(lambda: kin.jacobian(x1), number=5_000)
    print(
        f"jacobian(x, q, check=False): {t_jac * 1e6:.2f} us/call; "
        f"jacobian(x) with IK and condition check: {t_jac_c * 1e6:.2f} us/call"
    )
    t_all = best_time(lambda: kin.forward_all(q1), number=200, repeat=3)
    print(f"forward_all: {t_all * 1e3:.2f} ms/call ({len(kin.forward_all(q1))} modes)")
    figures.add("jacobian(x, q, check=False)", t_jac * 1e6, "us")
    figures.write(json_path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
