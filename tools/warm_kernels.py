"""Compile the real-time kernels of h4_control once, so no node start or test compiles them.

numba caches each compiled kernel beside its module; a fresh clone or a rebuilt install has
no cache, and the first process to call a kernel compiles it (seconds). ``make setup`` runs
this after ``colcon build`` for both copies of the package: the installed one (what
``ros2 run`` starts) and the source tree (what the unit tests import).

Usage: ``python tools/warm_kernels.py [--source]``, inside the environment.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> int:
    """Warm the kernels; print where and how long it took."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        '--source',
        action='store_true',
        help='the source tree (src/) instead of the installed package',
    )
    args = parser.parse_args()
    if args.source:
        sys.path[:0] = [str(ROOT / 'src' / 'h4_kinematics'), str(ROOT / 'src' / 'h4_control')]
    t0 = time.perf_counter()
    import h4_control
    from h4_control.control.core import ControllerCore
    from h4_control.model.robot_params import load_robot
    from h4_control.plant.drive_model import DriveModel

    robot = load_robot(ROOT / 'config' / 'h4.yaml')
    drive_s, _ = DriveModel(robot).warm_up()
    core_s = ControllerCore(robot).warm_up()
    where = Path(h4_control.__file__).parent
    print(
        f'h4 setup: kernels ready in {where} ({time.perf_counter() - t0:.1f} s: plant '
        f'{drive_s:.1f} s, controller {core_s:.1f} s)'
    )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
