"""Starting and stopping the node processes (used by ``maglev-guideway cosim``, the tests and
the benchmark).

Every process gets ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (DDS discovery on loopback
only) and a ROS domain id that no other run of this project on the machine holds at the same
time: :func:`allocate_domain_id` takes an exclusive ``flock`` on
``/tmp/maglev_guideway_domains/<id>.lock`` for as long as the returned :class:`DomainLease`
lives.
"""
from __future__ import annotations

import errno
import fcntl
import os
import random
import signal
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Callable, Mapping, Sequence

from .. import linux

LOCK_DIR = Path(os.environ.get("MAGLEV_GUIDEWAY_LOCK_DIR", "/tmp/maglev_guideway_domains"))
#: Domain ids handed out (Fast DDS on Linux: 0..101 keeps the ports below the ephemeral range;
#: 0 is everyone's default, so it is avoided).
DOMAIN_RANGE = range(1, 102)


@dataclass
class DomainLease:
    """A ROS domain id held exclusively (among this project's runs) until :meth:`release`."""

    domain_id: int
    _handle: IO[str] | None

    def release(self) -> None:
        """Give the id back."""
        if self._handle is not None:
            try:
                fcntl.flock(self._handle, fcntl.LOCK_UN)
            finally:
                self._handle.close()
                self._handle = None

    def __enter__(self) -> "DomainLease":
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def allocate_domain_id(preferred: int | None = None) -> DomainLease:
    """Lease a free domain id (``preferred`` if given, else a random free one)."""
    LOCK_DIR.mkdir(parents=True, exist_ok=True)
    candidates = [preferred] if preferred is not None else random.sample(list(DOMAIN_RANGE), len(DOMAIN_RANGE))
    for domain_id in candidates:
        handle = open(LOCK_DIR / f"{domain_id}.lock", "a+")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            handle.close()
            if exc.errno in (errno.EAGAIN, errno.EACCES):
                continue
            raise
        return DomainLease(int(domain_id), handle)
    raise RuntimeError(f"no free ROS domain id in {DOMAIN_RANGE.start}..{DOMAIN_RANGE.stop - 1}")


def ros_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """The environment of a node process: loopback discovery, the domain id, unbuffered output."""
    env = dict(os.environ if base is None else base)
    env.pop("ROS_LOCALHOST_ONLY", None)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", ROS_DOMAIN_ID=str(int(domain_id)),
               PYTHONUNBUFFERED="1", OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    root = str(Path(__file__).resolve().parents[2])  # so `python -m maglev_guideway...` works uninstalled
    env["PYTHONPATH"] = root + (os.pathsep + env["PYTHONPATH"] if env.get("PYTHONPATH") else "")
    return env


def node_command(node: str, ros_args: Sequence[str] = ()) -> list[str]:
    """``python -m maglev_guideway.nodes.<node> --ros-args ...`` with this interpreter."""
    cmd = [sys.executable, "-m", f"maglev_guideway.nodes.{node}"]
    if ros_args:
        cmd += ["--ros-args", *ros_args]
    return cmd


def _die_with_parent(parent: int) -> Callable[[], None] | None:
    """A ``preexec_fn`` that makes the child get SIGTERM when the parent dies (Linux
    ``prctl(PR_SET_PDEATHSIG)``, :func:`maglev_guideway.linux.die_with_parent`), however the parent
    dies (SIGKILL included); None elsewhere."""
    if linux.libc_function("prctl") is None:  # looked up here, before the fork
        return None

    def preexec() -> None:
        linux.die_with_parent(parent, signal.SIGTERM)
    return preexec


def start(cmd: Sequence[str], env: Mapping[str, str], log_path: Path | str | None = None) -> subprocess.Popen:
    """Start a process in its own session, output to ``log_path`` (or discarded).

    The child ends (SIGTERM, a clean node shutdown) when this process dies, however it dies
    (SIGKILL, an OOM kill, a CI timeout): no orphaned node keeps waiting in lockstep.
    """
    out: int | IO[bytes] = subprocess.DEVNULL
    if log_path is not None:
        out = open(log_path, "wb")
    proc = subprocess.Popen(list(cmd), env=dict(env), stdout=out, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL, start_new_session=True,
                            preexec_fn=_die_with_parent(os.getpid()))
    if log_path is not None:
        out.close()  # type: ignore[union-attr]
    return proc


def stop(proc: subprocess.Popen, timeout: float = 10.0, sig: int = signal.SIGINT) -> int:
    """Stop ``proc`` (``sig``, then SIGTERM, then SIGKILL); return its exit code."""
    if proc.poll() is None:
        for s, wait in ((sig, timeout), (signal.SIGTERM, 3.0), (signal.SIGKILL, 3.0)):
            try:
                proc.send_signal(s)
            except ProcessLookupError:
                break
            try:
                proc.wait(wait)
                break
            except subprocess.TimeoutExpired:
                continue
    return int(proc.wait())


def wait_exit(proc: subprocess.Popen, timeout: float) -> int | None:
    """The exit code of ``proc`` if it ends within ``timeout`` s, else None."""
    try:
        return int(proc.wait(timeout))
    except subprocess.TimeoutExpired:
        return None
