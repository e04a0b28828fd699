"""One writer per results folder: an OS-level lock taken before anything in the folder is written.

``FolderLock(folder)`` holds ``flock(LOCK_EX | LOCK_NB)`` on ``folder/.cosim.lock``, a small JSON
file naming the holder (PID, host, start time, command). The kernel releases the lock when the
holder's process ends in any way (exit, crash, SIGKILL), so a lock is never left held: a second
process either takes it at once or is refused at once with one line naming the folder and the
holder. A lock file whose PID is gone (the holder was killed) is taken over, and the taker says
so. Used by ``cosim run``, ``sweep``, ``paper``, ``tune`` and ``animate``'s output
(:func:`cosim.core.simulation.simulate_trial` locks a trial's folder; the study runners lock theirs).

The lock is advisory and local: two machines writing one folder over NFS are not kept apart
(``flock`` over NFS is emulated with ``fcntl`` locks on Linux, which NFSv4 does honour; older
NFS setups may not).
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import socket
import sys
import time
from pathlib import Path

LOCK_FILE = ".cosim.lock"
ORPHAN_WAIT_S = 15.0    # how long a lock whose named holder is gone may stay held (a child stopping)


class FolderLockedError(RuntimeError):
    """Another process holds the folder's lock; the message names it (exit status 2 in the CLI)."""


class FolderLock:
    """The exclusive lock of one results folder (module docstring). A context manager; reentrant
    within a process (a run inside a sweep's own folder lock of a subfolder is another folder)."""

    _held: dict[str, FolderLock] = {}    # resolved folder -> its lock, in this process

    def __init__(self, folder, *, what: str = "results folder", report=None):
        self.folder = Path(folder)
        self.what = what
        self.report = report if report is not None else (lambda line: print(line, file=sys.stderr))
        self._fd: int | None = None
        self._depth = 0

    @property
    def path(self) -> Path:
        return self.folder / LOCK_FILE

    def acquire(self) -> FolderLock:
        key = str(self.folder.resolve())
        held = FolderLock._held.get(key)
        if held is not None:           # this process already holds it (nested use)
            held._depth += 1
            return held
        self.folder.mkdir(parents=True, exist_ok=True)
        orphan_deadline = None
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                # held, but the process named in it is gone: its trial's child (which shares the
                # lock) is stopping after it (cosim.core.plant_watch); it lets go within seconds
                now = time.monotonic()
                if orphan_deadline is None and not _alive(self._holder().get("pid")):
                    orphan_deadline = now + ORPHAN_WAIT_S
                if orphan_deadline is not None and now < orphan_deadline:
                    time.sleep(0.05)
                    continue
                raise FolderLockedError(self._refusal()) from None
            # the holder before us may have removed the file after we opened it: then our lock
            # is on a file nobody else sees; open the path again
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        previous = _read_holder(fd)
        if previous and not _alive(previous.get("pid")):
            self.report(f"cosim: taking over the lock of {self.folder} left by process "
                        f"{previous.get('pid')} (started {previous.get('started', '?')}), "
                        "which is no longer running")
        holder = {"pid": os.getpid(), "host": socket.gethostname(),
                  "started": time.strftime("%Y-%m-%d %H:%M:%S"), "command": " ".join(sys.argv)[:300]}
        os.ftruncate(fd, 0)
        os.pwrite(fd, json.dumps(holder).encode(), 0)
        self._fd = fd
        self._depth = 1
        FolderLock._held[key] = self
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        self._depth -= 1
        if self._depth > 0:
            return
        FolderLock._held.pop(str(self.folder.resolve()), None)
        fd, self._fd = self._fd, None
        with contextlib.suppress(OSError):
            self.path.unlink()      # while still holding it: nobody can have locked it meanwhile
        os.close(fd)

    def _holder(self) -> dict:
        with contextlib.suppress(OSError, ValueError):
            holder = json.loads(self.path.read_text() or "{}")
            return holder if isinstance(holder, dict) else {}
        return {}

    def _refusal(self) -> str:
        holder = self._holder()
        who = (f"process {holder.get('pid', '?')} on {holder.get('host', '?')}, started "
               f"{holder.get('started', '?')}" if holder else "another process")
        return (f"{self.what} {self.folder} is in use by {who}; wait for it to end, or choose "
                "another folder")

    def __enter__(self):
        held = self.acquire()
        if held is not self:      # nested: the outer lock object counts the depth
            self._fd, self._depth = None, 0
            self._outer = held
        return self

    def __exit__(self, *exc):
        outer = getattr(self, "_outer", None)
        if outer is not None:
            outer.release()
            self._outer = None
        else:
            self.release()
        return False


def refuse_if_locked(folder, what: str = "results folder") -> None:
    """Raise :class:`FolderLockedError` at once when a live process holds ``folder``'s lock: the
    CLI's early check, before it imports the simulation (seconds on a busy machine), so that a
    second writer is refused within a second. The lock itself is taken later, by the writer."""
    lock = FolderLock(folder, what=what)
    try:
        fd = os.open(lock.path, os.O_RDONLY | os.O_CLOEXEC)
    except OSError:
        return      # no lock file (or no folder): nobody holds it
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as exc:
        if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES) and _alive(lock._holder().get("pid")):
            raise FolderLockedError(lock._refusal()) from None
    finally:
        os.close(fd)


def _read_holder(fd: int) -> dict:
    with contextlib.suppress(OSError, ValueError):
        data = os.pread(fd, 4096, 0)
        return json.loads(data) if data.strip() else {}
    return {}


def _alive(pid) -> bool:
    if not isinstance(pid, int) or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True

