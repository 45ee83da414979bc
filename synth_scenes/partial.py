"""The output side of generation: path checks, the lock, the resumable partial directory, publishing.

For an output ``DIR`` generation works in ``DIR.partial`` (frames written one by one, atomically,
each file's size and SHA-256 recorded in ``frames.jsonl`` first, see ``frames``), holds an exclusive
``flock`` on ``.DIR.lock`` beside it (released by the kernel when the process dies, SIGKILL
included), and finally renames the finished directory to ``DIR``. A rerun with the same config hash
resumes a partial directory left by a dead process: frames whose files match their records are kept,
missing ones rendered, and damaged ones (truncated, altered: not matching their records) removed,
named in a warning and rendered again (:meth:`PartialDir.verify_frames`). A partial directory of
another config is emptied and reused (with a warning); one whose lock is held by a live process is
refused with :class:`OutputInUse`. Leftovers of dead processes
(``DIR.tmp-<pid>`` of generator version 1, ``DIR.old-<pid>``, stray temporary files) are removed.

The lock is per host: on a network filesystem without ``flock`` support two hosts writing the
same ``DIR`` are not kept apart.
"""

from __future__ import annotations

import errno
import fcntl
import json
import logging
import os
import re
import shutil
import socket
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .dataset import DEPTH_DIR, IMAGES_DIR
from .frames import FRAME_RECORDS, append_records, depth_name, frame_name, matching_sha256, read_records, record_line
from .safe_io import atomic_write_text, read_text, write_errors

__all__ = [
    "OutputInUse",
    "check_output_path",
    "check_output_file",
    "partial_path",
    "lock_path",
    "clean_stale",
    "PartialDir",
    "FrameCheck",
    "pid_alive",
    "publish",
]

logger = logging.getLogger(__name__)

PARTIAL_MARKER = "partial.json"
SHARDS_DIR = "shards"
_PARTIAL_FORMAT = "synth_scenes.partial"
_PID_SUFFIX = re.compile(r"\.(?:tmp|old)-(\d+)$")
_TMP_FILE = re.compile(r"\.tmp-(\d+)(?:\.[^.]*)?$")  # safe_io.atomic_path's, with or without a suffix


class OutputInUse(ValueError):
    """The output directory is being written by another live process."""


def pid_alive(pid: int) -> bool:
    """Whether process ``pid`` exists on this host (a process of another user counts as alive)."""
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def partial_path(out: Path) -> Path:
    """``DIR.partial``: where the frames of ``DIR`` are written until it is complete."""
    return out.parent / f"{out.name}.partial"


def lock_path(out: Path) -> Path:
    """``.DIR.lock``: the lock file beside ``DIR``."""
    return out.parent / f".{out.name}.lock"


def check_output_path(out: str | os.PathLike) -> Path:
    """Check, before any work, that a dataset can be written at ``out``; returns it as a ``Path``.

    ``ValueError`` if ``out`` (or ``DIR.partial``) is an existing file, if a parent is a file, or
    if the nearest existing parent directory is not writable (probed by creating a file there).
    """
    out = Path(out)
    if out.name in ("", ".", ".."):
        raise ValueError(f"output must name a directory, got {str(out)!r}")
    for p in (out, partial_path(out)):
        if p.exists() and not p.is_dir():
            raise ValueError(f"output {p} exists and is a file, not a directory; choose another output path")
    parent = _nearest_existing_parent(out)
    _probe_writable(out if out.is_dir() else parent)
    return out


def _nearest_existing_parent(path: Path) -> Path:
    parent = path.parent
    while not parent.exists():
        if parent.is_symlink():  # a dangling symlink
            raise ValueError(f"output parent {parent} is a broken symlink")
        parent = parent.parent
    if not parent.is_dir():
        raise ValueError(f"output parent {parent} is a file, not a directory; choose another output path")
    return parent


def _probe_writable(folder: Path) -> None:
    try:
        fd, probe = tempfile.mkstemp(prefix=".synth-scenes-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"cannot write to {folder}: {exc.strerror or exc}; choose another output path") from None


def check_output_file(path: str | os.PathLike) -> Path:
    """Check, before any work, that a file can be written at ``path`` (not a directory; the nearest
    existing parent is a writable directory); returns it as a ``Path``."""
    path = Path(path)
    if path.is_dir():
        raise ValueError(f"output {path} is a directory, not a file; choose another output path")
    _probe_writable(path.parent if path.parent.is_dir() else _nearest_existing_parent(path))
    return path


def clean_stale(out: Path) -> list[Path]:
    """Remove ``DIR.tmp-<pid>`` / ``DIR.old-<pid>`` beside ``out`` whose process is dead; returns them."""
    removed = []
    if not out.parent.is_dir():
        return removed
    for p in out.parent.iterdir():
        if not p.name.startswith(f"{out.name}."):
            continue
        m = _PID_SUFFIX.search(p.name)
        if m is None or p.name != f"{out.name}{m.group(0)}" or pid_alive(int(m.group(1))):
            continue
        logger.info("removing %s, left behind by dead process %s", p, m.group(1))
        shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
        removed.append(p)
    return removed


def _remove_stray_tmp_files(folder: Path) -> None:
    """Delete temporary files (``.NAME[.<random>].tmp-<pid>[SUFFIX]``) of dead processes in ``folder``."""
    if not folder.is_dir():
        return
    for p in folder.iterdir():
        m = _TMP_FILE.search(p.name)
        if m is not None and p.name.startswith(".") and not pid_alive(int(m.group(1))):
            p.unlink(missing_ok=True)


@dataclass
class FrameCheck:
    """What :meth:`PartialDir.verify_frames` found: ``complete`` frame indices (every file matches its
    record), ``damaged`` file names (present but not matching; removed), ``sha256`` of each file of
    the complete frames."""

    complete: list[int] = field(default_factory=list)
    damaged: list[str] = field(default_factory=list)
    sha256: dict[str, str] = field(default_factory=dict)


def _some(names: list[str], k: int = 10) -> str:
    return ", ".join(names[:k]) + (f" and {len(names) - k} more" if len(names) > k else "")


class PartialDir:
    """``DIR.partial`` held under the lock; use as a context manager (:meth:`acquire`).

    On entry the lock is taken (or :class:`OutputInUse` raised), stale leftovers are cleaned and the
    directory is prepared for ``config_hash``: resumed if it holds frames of the same config,
    emptied if it holds another config's. On exit (normally or by an exception) the lock file is
    removed; the partial directory stays for a later resume unless :meth:`publish` moved it.
    """

    def __init__(self, out: Path, config_hash: str):
        self.out = Path(out)
        self.path = partial_path(self.out)
        self.config_hash = config_hash
        self._lock_fd: int | None = None
        self.resumed = False

    # ------------------------------------------------------------------ lock
    def __enter__(self) -> PartialDir:
        self.out.parent.mkdir(parents=True, exist_ok=True)
        lock = lock_path(self.out)
        while True:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError as exc:
                os.close(fd)
                if exc.errno not in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                    raise
                raise OutputInUse(
                    f"{self.out} is being generated by another process ({_read_owner(lock)}); "
                    "wait for it to finish or stop it, then rerun to resume"
                ) from None
            try:  # the holder may have removed the file after we opened it: lock the current one
                same = os.fstat(fd).st_ino == os.stat(lock).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        self._lock_fd = fd
        os.ftruncate(fd, 0)
        os.write(fd, f"pid {os.getpid()} on {socket.gethostname()}, config hash {self.config_hash}\n".encode())
        try:
            clean_stale(self.out)
            self._prepare()
        except BaseException:
            self._release()
            raise
        return self

    def __exit__(self, *exc: Any) -> None:
        self._release()

    def _release(self) -> None:
        if self._lock_fd is None:
            return
        try:  # remove the lock file while holding it; a process that opened it before retries safely
            lock_path(self.out).unlink(missing_ok=True)
        finally:
            os.close(self._lock_fd)
            self._lock_fd = None

    # ------------------------------------------------------------------ contents
    def _prepare(self) -> None:
        p = self.path
        if p.is_dir() and any(p.iterdir()):
            marker = _read_marker(p / PARTIAL_MARKER)
            if marker is None:
                raise ValueError(
                    f"{p} exists but is not a synth_scenes partial dataset (no readable {PARTIAL_MARKER}); "
                    "remove it or choose another --out"
                )
            if marker.get("config_hash") == self.config_hash:
                self.resumed = True
            else:
                logger.warning(
                    "%s holds frames of another config (hash %s, not %s): deleting them and starting over",
                    p,
                    marker.get("config_hash"),
                    self.config_hash,
                )
                for child in p.iterdir():
                    shutil.rmtree(child) if child.is_dir() and not child.is_symlink() else child.unlink()
        with write_errors(p):
            p.mkdir(parents=True, exist_ok=True)
        atomic_write_text(
            p / PARTIAL_MARKER,
            json.dumps({"format": _PARTIAL_FORMAT, "config_hash": self.config_hash}) + "\n",
        )
        for sub in (IMAGES_DIR, DEPTH_DIR):
            _remove_stray_tmp_files(p / sub)
        self.merge_leftover_shards()

    def shard_root(self) -> Path:
        return self.path / SHARDS_DIR

    def merge_shard(self, shard: Path) -> int:
        """Move the frame files of ``shard`` that match the shard's records into the partial directory
        (their records appended to its own first); returns how many RGB frames moved."""
        records = read_records(shard)
        moves: list[tuple[Path, str]] = []
        skipped: list[str] = []
        for sub in (DEPTH_DIR, IMAGES_DIR):  # depth first: an RGB file means a complete frame
            src = shard / sub
            if not src.is_dir():
                continue
            for f in sorted(src.iterdir()):
                name = f"{sub}/{f.name}"
                if f.name.startswith(".") or f.suffix != ".png":
                    continue
                if matching_sha256(f, records.get(name)) is None:
                    skipped.append(name)
                    continue
                moves.append((f, name))
        if skipped:
            logger.warning(
                "%s: %d file(s) do not match their recorded size and SHA-256, not merged (rendered again): %s",
                shard,
                len(skipped),
                _some(skipped),
            )
        with write_errors(self.path):
            append_records(self.path, [record_line(name, *records[name]) for _, name in moves])
            for f, name in moves:
                (self.path / name).parent.mkdir(exist_ok=True)
                os.replace(f, self.path / name)
        shutil.rmtree(shard, ignore_errors=True)
        return sum(name.startswith(f"{IMAGES_DIR}/") for _, name in moves)

    def verify_frames(self, n: int, depth: bool) -> FrameCheck:
        """Check frames ``0..n-1`` against the recorded sizes and SHA-256 (files are read).

        A frame is complete when its RGB file (and depth file, with ``depth``) matches its record; one
        with no RGB file is missing. Files of any other frame (damaged: truncated, altered, unrecorded)
        are removed, so the frame is rendered again. The record file is then rewritten (atomically)
        with the complete frames' records only.
        """
        records = read_records(self.path)
        check = FrameCheck()
        for i in range(n):
            names = ([depth_name(i)] if depth else []) + [frame_name(i)]
            if not (self.path / frame_name(i)).exists():
                continue
            sums = {name: matching_sha256(self.path / name, records.get(name)) for name in names}
            if all(sums.values()):
                check.complete.append(i)
                check.sha256.update(sums)
                continue
            check.damaged.extend(name for name, sha in sums.items() if sha is None)
            for name in names:
                (self.path / name).unlink(missing_ok=True)
        atomic_write_text(
            self.path / FRAME_RECORDS,
            "".join(record_line(name, records[name][0], sha) for name, sha in check.sha256.items()),
        )
        if check.damaged:
            logger.warning(
                "%s: %d frame file(s) do not match their recorded size and SHA-256 (damaged after they were "
                "written): rendering them again: %s",
                self.path,
                len(check.damaged),
                _some(check.damaged),
            )
        return check

    def merge_leftover_shards(self) -> None:
        """Merge shard directories left by an interrupted run (complete ones and the temporary ones
        of dead processes: their files are individually complete); leave those of live processes."""
        root = self.shard_root()
        if not root.is_dir():
            return
        for shard in sorted(root.iterdir()):
            m = _PID_SUFFIX.search(shard.name)
            if m is not None and pid_alive(int(m.group(1))) and int(m.group(1)) != os.getpid():
                continue
            n = self.merge_shard(shard)
            if n:
                logger.info("merged %d frames from %s", n, shard)

    def publish(self) -> Path:
        """Rename the directory to ``DIR``, then drop the bookkeeping (marker, frame records, shard folder).

        The rename comes first: if it fails (a full disk, no permission), the partial directory is left
        exactly as it was, so a rerun resumes it. (A process killed between the two leaves the two small
        bookkeeping files in ``DIR``, which readers ignore.)"""
        shutil.rmtree(self.shard_root(), ignore_errors=True)
        with write_errors(self.out):
            publish(self.path, self.out)
        (self.out / PARTIAL_MARKER).unlink(missing_ok=True)
        (self.out / FRAME_RECORDS).unlink(missing_ok=True)
        return self.out


def _read_marker(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(read_text(path))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and data.get("format") == _PARTIAL_FORMAT else None


def _read_owner(lock: Path) -> str:
    try:
        return lock.read_text().strip() or "owner unknown"
    except OSError:
        return "owner unknown"


def publish(tmp: Path, out: Path) -> None:
    """Move the finished ``tmp`` directory to ``out``, replacing an old dataset there (moved to
    ``DIR.old-<pid>`` first, restored if the rename fails)."""
    if not out.exists():
        os.replace(tmp, out)
        return
    old = out.parent / f"{out.name}.old-{os.getpid()}"
    if old.exists():
        shutil.rmtree(old)
    os.replace(out, old)
    try:
        os.replace(tmp, out)
    except BaseException:
        os.replace(old, out)
        raise
    shutil.rmtree(old, ignore_errors=True)
