"""Rewrite the manylinux build paths in the ROS wheels' exported CMake files.

The ros-jazzy-* wheels were built under manylinux, and the CMake targets they export (for
example ``share/std_msgs/cmake/export_std_msgs__rosidl_generator_pyExport.cmake``) name that
build machine's interpreter: ``/opt/python/cpXY-cpXY/include/pythonX.Y`` and its numpy include
directory. A package that builds interfaces against them (h4_interfaces) fails to configure
unless those paths point at this interpreter's headers instead.

The rewrite is idempotent: a second run finds nothing left to change and says so. It fails
(exit 1) with a one-line reason when an expected file or a replacement directory is missing.

Usage: ``python tools/fix_wheel_cmake_paths.py [PREFIX]`` (default: ``sys.prefix``).
"""

from __future__ import annotations

import re
import sys
import sysconfig
from pathlib import Path

import numpy as np

# One exported file that every install of ros-jazzy-common-interfaces has: if it is missing,
# the prefix is not the venv the wheels were installed into.
SENTINEL = 'share/std_msgs/cmake/export_std_msgs__rosidl_generator_pyExport.cmake'
MANYLINUX = re.compile(r'/opt/python/cp\d+-cp\d+(?P<rest>/[^;"\s)]*)')


def replacement_for(rest: str, python_include: str, numpy_include: str) -> str:
    """Map the part of a manylinux path after ``/opt/python/cpXY-cpXY`` to a local path.

    Args:
        rest: the path suffix, e.g. ``/include/python3.11``.
        python_include: this interpreter's C header directory.
        numpy_include: this numpy's C header directory.

    Returns:
        The local directory that replaces the whole manylinux path.

    Raises:
        ValueError: for a suffix this script does not know how to map.
    """
    if re.fullmatch(r'/include/python\d+\.\d+', rest):
        return python_include
    if re.fullmatch(r'/lib/python\d+\.\d+/site-packages/numpy/_core/include', rest):
        return numpy_include
    msg = f'unknown manylinux path suffix {rest!r}: extend tools/fix_wheel_cmake_paths.py'
    raise ValueError(msg)


def fix_prefix(prefix: Path) -> int:
    """Rewrite every exported CMake file below ``prefix/share``.

    Args:
        prefix: the venv (ament) prefix.

    Returns:
        The number of files changed.
    """
    python_include = sysconfig.get_paths()['include']
    numpy_include = np.get_include()
    for needed in (python_include, numpy_include):
        if not Path(needed, 'Python.h' if needed == python_include else 'numpy').exists():
            msg = f'include directory {needed} is missing its headers'
            raise FileNotFoundError(msg)
    if not (prefix / SENTINEL).is_file():
        msg = f'{prefix / SENTINEL} not found: are the ROS wheels installed in {prefix}?'
        raise FileNotFoundError(msg)

    changed = 0
    for path in sorted((prefix / 'share').glob('*/cmake/*.cmake')):
        text = path.read_text()
        new = MANYLINUX.sub(
            lambda m: replacement_for(m.group('rest'), python_include, numpy_include), text
        )
        if new != text:
            path.write_text(new)
            changed += 1
    return changed


def main(argv: list[str]) -> int:
    """Command-line entry point; returns the exit code."""
    prefix = Path(argv[1] if len(argv) > 1 else sys.prefix)
    try:
        changed = fix_prefix(prefix)
    except (FileNotFoundError, ValueError) as err:
        print(f'fix_wheel_cmake_paths: {err}', file=sys.stderr)
        return 1
    if changed:
        print(f'fix_wheel_cmake_paths: rewrote manylinux include paths in {changed} files')
    else:
        print('fix_wheel_cmake_paths: exported CMake files already point at this interpreter')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv))
