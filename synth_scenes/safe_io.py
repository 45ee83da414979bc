"""Safe file I/O: names resolved inside a root, strict UTF-8 text, and the one atomic writer.

Datasets are shared, so their files are untrusted input: an image name read from a manifest or
a pose file must not reach outside the dataset directory (absolute paths, ``..``, a symlink
pointing elsewhere), and a text file must be plain UTF-8 without a byte-order mark.

Every file ``synth_scenes`` and ``reloc`` write goes through :func:`atomic_path`: a temporary file
``.NAME.<random>.tmp-<pid>SUFFIX`` in the destination directory, then ``os.replace``, so a reader (or a
resumed run) sees either the whole file or the previous version, never a half-written one; on any
error the temporary file is removed. :func:`atomic_paths` does the same for several files that belong
together (all or none are replaced). A failed write (no space left on device, quota, read-only file
system, no permission) raises :class:`OutputWriteError`, an ``OSError`` and a ``ValueError`` whose one
line names the output path and the cause: the CLIs report it in one line with exit status 2.
:func:`file_sha256` checksums a file (the partial directory's frame records and a dataset's
``checksums.sha256``).
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path, PurePosixPath, PureWindowsPath

__all__ = [
    "UnsafePathError",
    "OutputPathError",
    "OutputWriteError",
    "WRITE_ERRNOS",
    "resolve_inside",
    "read_text",
    "atomic_path",
    "atomic_paths",
    "atomic_write_bytes",
    "atomic_write_text",
    "write_errors",
    "tmp_suffix",
    "file_sha256",
]

_BOM = b"\xef\xbb\xbf"

WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM})
"""The errors of a destination that cannot take a file: full disk, quota, file size limit, read-only
file system, no permission (what :func:`write_errors` turns into :class:`OutputWriteError` by default)."""


class UnsafePathError(ValueError):
    """A name read from a dataset file points outside the dataset directory."""


class OutputPathError(ValueError):
    """An output path cannot be written (a file where a folder is needed, no permission, ...)."""


class OutputWriteError(OSError, OutputPathError):
    """Writing an output failed: ``errno`` and ``strerror`` of the cause, ``filename`` the output's path.

    ``str()`` is one line, ``cannot write PATH: no space left on device``. An ``OSError`` (code that
    catches I/O errors keeps working) and a ``ValueError`` (the CLIs' one-line error, exit status 2)."""

    def __str__(self) -> str:
        cause = self.strerror or "write failed"
        return f"cannot write {self.filename}: {cause[:1].lower()}{cause[1:]}"


def _write_error(exc: OSError, path: str | os.PathLike) -> OutputWriteError:
    return OutputWriteError(exc.errno, exc.strerror or str(exc) or type(exc).__name__, str(path))


@contextlib.contextmanager
def write_errors(path: str | os.PathLike, errnos: frozenset[int] | None = WRITE_ERRNOS) -> Iterator[None]:
    """Raise an ``OSError`` of the block whose ``errno`` is in ``errnos`` (``None``: any) as
    :class:`OutputWriteError` naming the file the error names, else ``path``."""
    try:
        yield
    except OutputWriteError:
        raise
    except OSError as exc:
        if errnos is not None and exc.errno not in errnos:
            raise
        raise _write_error(exc, exc.filename or path) from exc


def resolve_inside(root: str | os.PathLike, name: str, source: str = "entry") -> Path:
    """The path of ``name`` (a relative, '/'-separated name) inside ``root``.

    Refuses, with :class:`UnsafePathError` naming ``source`` and the entry: empty names, absolute
    paths (POSIX or Windows, drive letters included), any ``..`` component, backslashes, NUL
    bytes, and names whose resolved path (symlinks followed) leaves ``root``.
    """
    if not isinstance(name, str) or not name:
        raise UnsafePathError(f"{source}: image name must be a non-empty string, got {name!r}")
    why = None
    if "\0" in name or "\\" in name:
        why = "it contains a NUL byte or a backslash"
    elif PurePosixPath(name).is_absolute() or PureWindowsPath(name).is_absolute() or PureWindowsPath(name).drive:
        why = "it is an absolute path"
    elif ".." in PurePosixPath(name).parts:
        why = "it contains '..'"
    if why is None:
        base = Path(root).resolve()
        path = (base / name).resolve()
        if not path.is_relative_to(base):
            why = "it resolves outside the dataset directory (symlink)"
    if why is not None:
        raise UnsafePathError(f"{source}: refusing image name {name!r}: {why}; names must stay inside {root}")
    return Path(root) / name


def read_text(path: str | os.PathLike) -> str:
    """The text of a UTF-8 file; ``ValueError`` naming the file and line for a byte-order mark
    or bytes that are not UTF-8. ``FileNotFoundError`` if missing."""
    path = Path(path)
    data = path.read_bytes()
    if data.startswith(_BOM):
        raise ValueError(f"{path}:1: file starts with a UTF-8 byte-order mark (BOM); save it as UTF-8 without BOM")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise ValueError(
            f"{path}:{line}: not UTF-8 text (byte 0x{data[exc.start]:02x} at offset {exc.start})"
        ) from None


def tmp_suffix() -> str:
    """The marker of this process's temporary files and folders: ``.tmp-<pid>``."""
    return f".tmp-{os.getpid()}"


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, parents: bool = False) -> Iterator[Path]:
    """Yield a new empty temporary file beside ``path`` (same suffix, ordinary ``0o666`` minus umask
    permissions); when the block succeeds, move it onto ``path`` with ``os.replace``.

    ``parents``: create the parent folder first if needed. On any exception (Ctrl-C and SIGTERM
    included) the temporary file is removed and ``path`` is left as it was; an ``OSError`` is raised as
    :class:`OutputWriteError` naming ``path``.
    """
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{secrets.token_hex(4)}{tmp_suffix()}{path.suffix}")
    with write_errors(path, errnos=None):
        if parents:
            path.parent.mkdir(parents=True, exist_ok=True)
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_CLOEXEC, 0o666))
        try:
            yield tmp
            os.replace(tmp, path)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise


@contextlib.contextmanager
def atomic_paths(*paths: str | os.PathLike, parents: bool = False) -> Iterator[list[Path]]:
    """:func:`atomic_path` for files that belong together: one temporary path per file, written in the
    block; they are moved onto ``paths`` only when the whole block succeeds, none otherwise (every
    temporary file removed), so a write error (a full disk) leaves all the old files. (The moves at the
    end are ``os.replace`` calls one after another, not one atomic step.) An :class:`OutputWriteError` of
    a temporary path names its file in ``paths``."""
    with contextlib.ExitStack() as stack:
        tmps = [stack.enter_context(atomic_path(p, parents=parents)) for p in paths]
        try:
            yield tmps
        except OutputWriteError as exc:
            final = {str(t): str(p) for t, p in zip(tmps, paths, strict=True)}.get(str(exc.filename))
            if final is None:
                raise
            raise OutputWriteError(exc.errno, exc.strerror, final) from exc


def atomic_write_bytes(path: str | os.PathLike, data: bytes, *, parents: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (:func:`atomic_path`). Returns ``path``."""
    with atomic_path(path, parents=parents) as tmp, open(tmp, "wb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: str | os.PathLike, text: str, encoding: str = "utf-8", *, parents: bool = False) -> Path:
    """:func:`atomic_write_bytes` of ``text`` encoded (UTF-8 by default: no BOM, line ends as given)."""
    return atomic_write_bytes(path, text.encode(encoding), parents=parents)


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes, as 64 lowercase hex digits (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(1 << 20):
            h.update(block)
    return h.hexdigest()
