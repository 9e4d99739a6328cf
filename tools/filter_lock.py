"""Filter ``pip freeze`` (stdin) down to installable pins (stdout) for requirements.lock.

The ros-* wheels also register inner distributions without the ``ros-`` prefix (for example
``rclpy==7.1.5`` inside ``ros-rclpy``); those are not on PyPI and are dropped.
"""

from __future__ import annotations

import re
import sys


def normalise(name: str) -> str:
    """Return the PEP 503 normal form of a distribution name."""
    return re.sub(r'[-_.]+', '-', name).lower()


def main() -> None:
    """Read pins from stdin, write the installable ones, sorted, to stdout."""
    pins = [line.strip() for line in sys.stdin if '==' in line]
    names = {normalise(p.split('==')[0]) for p in pins}
    keep = [
        p
        for p in pins
        if normalise(p.split('==')[0]).startswith('ros-')
        or f'ros-{normalise(p.split("==")[0])}' not in names
    ]
    sys.stdout.write(''.join(f'{p}\n' for p in sorted(keep, key=str.lower)))


if __name__ == '__main__':
    main()
