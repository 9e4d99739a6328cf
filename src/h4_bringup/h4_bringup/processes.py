"""Node processes: start h4 nodes as OS processes, on a ROS domain of their own, and stop them.

Shared by the stand-alone launcher and the graph-test harness:

- :func:`allocate_domain` reserves a ROS_DOMAIN_ID that no other h4 launcher or test on this
  machine holds (an flock on ``/tmp/h4-ros-domain-<id>.lock``, held while the lease lives);
- :func:`ros_environment` is the environment of a node process: LOCALHOST discovery on that
  domain, so DDS traffic never leaves this machine, and h4's Fast DDS profile;
- :class:`NodeProcess` starts one installed entry point (what ``ros2 run`` starts), its output
  in a log file, and stops it by PID: SIGINT, then SIGTERM, then SIGKILL; before it starts,
  the Fast DDS shared-memory files of dead processes go (:mod:`h4_bringup.stale_shm`).
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TYPE_CHECKING

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)

from h4_bringup.stale_shm import remove_stale_files

if TYPE_CHECKING:
    from collections.abc import Sequence

DOMAIN_RANGE = range(20, 100)  # Fast DDS maps domains 0..232 to ports; keep well inside
SIGINT_GRACE = 10.0  # s, time a node gets to exit after SIGINT
SIGTERM_GRACE = 3.0  # s


@dataclass
class DomainLease:
    """A ROS domain id reserved for one test; released by :meth:`release`."""

    domain_id: int
    _lock: IO[str]

    def release(self) -> None:
        """Give the domain id back."""
        fcntl.flock(self._lock, fcntl.LOCK_UN)
        self._lock.close()


def allocate_domain() -> DomainLease:
    """Reserve a ROS_DOMAIN_ID that no other h4 test process on this machine holds.

    Returns:
        The lease; the id stays reserved until ``release()``.

    Raises:
        RuntimeError: when every id of ``DOMAIN_RANGE`` is taken.
    """
    for domain_id in domain_order():
        lease = lease_domain(domain_id)
        if lease is not None:
            return lease
    msg = f'every ROS domain id in {DOMAIN_RANGE} is in use by another test'
    raise RuntimeError(msg)


def domain_order() -> list[int]:
    """The ids of ``DOMAIN_RANGE`` in the order this process tries them (from its PID on)."""
    start = os.getpid() % len(DOMAIN_RANGE)
    return [DOMAIN_RANGE[(start + k) % len(DOMAIN_RANGE)] for k in range(len(DOMAIN_RANGE))]


def lease_domain(domain_id: int) -> DomainLease | None:
    """Reserve ``domain_id`` unless another h4 process holds it (then return None)."""
    lock = open(f'/tmp/h4-ros-domain-{domain_id}.lock', 'w')  # noqa: SIM115 (held open)
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.close()
        return None
    return DomainLease(domain_id, lock)


def ros_environment(domain_id: int) -> dict[str, str]:
    """Return the environment for a node process: this one's, on ``domain_id``, LOCALHOST only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    profile = fastdds_profile()
    if profile is not None:
        env.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', str(profile))
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    return env


def fastdds_profile() -> Path | None:
    """The installed ``config/fastdds.xml`` (h4's Fast DDS discovery and heartbeat), or None."""
    try:
        path = Path(get_package_share_directory('h4_control')) / 'config' / 'fastdds.xml'
    except PackageNotFoundError:
        return None
    return path if path.is_file() else None


def executable(package: str, name: str) -> Path:
    """Return the installed entry point that ``ros2 run package name`` would start.

    Raises:
        FileNotFoundError: when the package or the executable is not installed.
    """
    try:
        prefix = get_package_prefix(package)
    except PackageNotFoundError:
        msg = (
            f'package {package} not found in the ament index:'
            ' build the workspace and source install/setup.bash'
        )
        raise FileNotFoundError(msg) from None
    path = Path(prefix) / 'lib' / package / name
    if not path.is_file():
        msg = f'{path} not found: build the workspace (make setup, or colcon build)'
        raise FileNotFoundError(msg)
    return path


@dataclass
class NodeProcess:
    """One node process: started with :meth:`start`, stopped with :meth:`stop`."""

    name: str
    argv: list[str]
    log_path: Path
    env: dict[str, str]
    expected_status: int = 0
    popen: subprocess.Popen[bytes] | None = None
    signals_needed: list[str] = field(default_factory=list)
    stopped: bool = False  # stop() was called: an exit is expected
    _echo: threading.Thread | None = None

    def start(self, echo: IO[str] | None = None) -> NodeProcess:
        """Start the process, its stdout and stderr going to ``log_path``.

        Args:
            echo: also copy every output line to this stream, prefixed ``[name]`` (the way
                ``ros2 launch`` shows its processes).
        """
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        log = self.log_path.open('wb')
        removed = remove_stale_files()
        if removed:  # before this node's participant can open one of them
            log.write(
                f'[h4] removed {len(removed)} stale Fast DDS files from /dev/shm:'
                f' {" ".join(removed)}\n'.encode()
            )
            log.flush()
        self.popen = subprocess.Popen(
            self.argv,
            stdout=log if echo is None else subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=self.env,
            start_new_session=True,  # a Ctrl-C at the terminal does not reach it twice
        )
        if echo is None:
            log.close()
        else:
            self._echo = threading.Thread(
                target=_copy_lines,
                args=(self.popen.stdout, log, echo, self.name),
                name=f'echo-{self.name}',
                daemon=True,
            )
            self._echo.start()
        return self

    @property
    def pid(self) -> int:
        """The process id (the ROS wheels re-exec in place, so it stays the same)."""
        assert self.popen is not None
        return self.popen.pid

    def running(self) -> bool:
        """Whether the process is still alive."""
        return self.popen is not None and self.popen.poll() is None

    def log(self) -> str:
        """The process's output so far."""
        return self.log_path.read_text(errors='replace') if self.log_path.exists() else ''

    def signal(self, sig: signal.Signals) -> None:
        """Send ``sig`` to this process only (by PID)."""
        if self.running():
            os.kill(self.pid, sig)

    def wait(self, timeout: float) -> int | None:
        """Wait up to ``timeout`` s for the exit; return the status, or None if still running."""
        assert self.popen is not None
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> int:
        """Stop the process: SIGINT, then SIGTERM, then SIGKILL; return its exit status.

        Every signal beyond the first SIGINT is recorded in ``signals_needed``.
        """
        assert self.popen is not None
        self.stopped = True
        if self.popen.poll() is not None:
            return self.popen.returncode
        self.signal(signal.SIGINT)
        status = self.wait(SIGINT_GRACE)
        if status is None:
            self.signals_needed.append('SIGTERM')
            self.signal(signal.SIGTERM)
            status = self.wait(SIGTERM_GRACE)
        if status is None:
            self.signals_needed.append('SIGKILL')
            self.signal(signal.SIGKILL)
            status = self.popen.wait()
        if self._echo is not None:
            self._echo.join(timeout=2.0)
        return status


def stop_all(processes: Sequence[NodeProcess]) -> list[str]:
    """Stop ``processes``, last started first; return the problems seen.

    A problem is a process that needed more than SIGINT, or exited with a status other than
    the one it was expected to have.
    """
    problems = []
    for proc in reversed(processes):
        status = proc.stop()
        if proc.signals_needed:
            problems.append(f'{proc.name} (pid {proc.pid}) needed {", ".join(proc.signals_needed)}')
        elif status != proc.expected_status:
            problems.append(
                f'{proc.name} (pid {proc.pid}) exited with status {status},'
                f' expected {proc.expected_status}'
            )
    return problems


def _copy_lines(pipe: IO[bytes], log: IO[bytes], echo: IO[str], name: str) -> None:
    """Copy a process's output to its log file and, prefixed with its name, to ``echo``."""
    with log:
        for raw in pipe:
            log.write(raw)
            log.flush()
            echo.write(f'[{name}] {raw.decode(errors="replace")}')
            echo.flush()


def param_text(value: object) -> str:
    """Render a parameter value the way ``--ros-args -p name:=value`` parses it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list | tuple):
        return '[' + ', '.join(param_text(v) for v in value) + ']'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


def node_argv(
    package: str,
    name: str,
    parameters: dict[str, object] | None = None,
    params_files: Sequence[Path] = (),
    ros_args: Sequence[str] = (),
) -> list[str]:
    """Return the command line of ``ros2 run package name --ros-args ...``."""
    argv = [str(executable(package, name)), '--ros-args']
    for path in params_files:
        argv += ['--params-file', str(path)]
    for key, value in (parameters or {}).items():
        argv += ['-p', f'{key}:={param_text(value)}']
    return argv + list(ros_args)
