"""One independent computation in a forked child process while the parent goes on.

A fixed point's checks are independent of each other: the decay simulation (25 hops of the
robot, ~3 s) needs nothing that the finite-difference and saltation checks compute. On a machine
with a second core, :class:`Forked` runs it there: ``os.fork`` gives the child the parent's
memory as it is (the compiled functions loaded, nothing pickled on the way in), the child sends
its result back pickled through a pipe, and :meth:`Forked.result` waits for it. The result is the
one the same call gives in the parent (the child runs the same code on the same numbers).

It runs the computation inline instead, at :meth:`Forked.result`, when forking is not safe or
pays nothing: no ``os.fork`` (not POSIX), fewer than two usable cores, other Python threads
alive (a Dask worker's thread pool: a fork copies only the calling thread, and a lock another
thread holds would stay held in the child), or ``$TRIPEDAL_PARALLEL=0``.
"""
from __future__ import annotations

import os
import pickle
import signal
import threading
from typing import Callable

PARALLEL_ENV = "TRIPEDAL_PARALLEL"


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def can_fork() -> bool:
    """Whether :class:`Forked` forks here (see the module docstring)."""
    if os.environ.get(PARALLEL_ENV, "").strip().lower() in ("0", "no", "off", "false"):
        return False
    return (hasattr(os, "fork") and _usable_cores() >= 2 and threading.active_count() == 1
            and threading.current_thread() is threading.main_thread())


class Forked:
    """``fn()`` started in a child process (or kept for inline evaluation, see the module
    docstring); :meth:`result` returns its value or raises its exception. Use it as a context
    manager, so that a parent leaving early (an exception, Ctrl-C) stops the child."""

    def __init__(self, fn: Callable[[], object]):
        self._fn, self._pid, self._fd = fn, None, None
        self.forked = can_fork()
        if not self.forked:
            return
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:                                  # the child: compute, send, leave at once
            os.close(read)
            try:
                try:
                    payload = pickle.dumps(("ok", fn()))
                except BaseException as exc:          # noqa: BLE001 - every failure goes to the parent
                    try:
                        payload = pickle.dumps(("error", exc))
                    except Exception:                 # noqa: BLE001 - an exception that does not pickle
                        payload = pickle.dumps(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))
                with os.fdopen(write, "wb") as out:
                    out.write(payload)
            finally:
                os._exit(0)                           # no atexit handlers, no flushing the parent's buffers
        os.close(write)
        self._pid, self._fd = pid, read

    def result(self):
        if not self.forked:
            return self._fn()
        if self._fd is None:
            raise RuntimeError("Forked.result: the result was already taken or the child was stopped")
        with os.fdopen(self._fd, "rb") as pipe:
            data = pipe.read()
        self._fd = None
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        if not data:
            raise RuntimeError(f"the forked computation ended without a result (wait status {status})")
        kind, value = pickle.loads(data)
        if kind == "error":
            raise value
        return value

    def stop(self) -> None:
        """Stop the child if it still runs (its result is then lost)."""
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            os.waitpid(self._pid, 0)
            self._pid = None
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()
        return False
