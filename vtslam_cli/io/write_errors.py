"""Writes the file system refuses (no space, read-only, no permission, a file where a folder should be).

They are the user's to fix, so they end in one line and exit 2, not a traceback. Kept apart from
``artefacts`` so that the CLI's top-level handler can use them without importing pyarrow.
"""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path

from vtslam_cli.errors import ArtefactError

__all__ = ["WRITE_ERRNOS", "errno_of", "file_system_error", "is_write_error", "write_error"]

#: errno values of a write refused by the file system (space, permission, a file where a folder should be):
#: they are the user's to fix, so they end in one line, not a traceback.
WRITE_ERRNOS = frozenset({
    errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS, errno.EACCES, errno.EPERM,
    errno.EEXIST, errno.ENOTDIR, errno.EISDIR,
})
_HINTS = {
    errno.ENOSPC: "free some space and rerun (finished work is kept)",
    errno.EDQUOT: "free some space and rerun (finished work is kept)",
    errno.EROFS: "the file system is read-only; choose another output folder",
    errno.EACCES: "choose a folder you may write to",
    errno.EPERM: "choose a folder you may write to",
}


_ARROW_ERRNO = re.compile(r"\[errno (\d+)\]")


#: numpy's message when a file took fewer bytes than written to it, which only a full disk does.
_SHORT_WRITE = re.compile(r"^\d+ requested and \d+ written$")


def errno_of(exc: OSError) -> int | None:
    """The errno of ``exc``; pyarrow's OSErrors carry it only in their message (``… [errno 28] …``), and
    numpy's short write (``43008 requested and 30688 written``, what ``np.save`` says on a full disk) none.
    """
    if exc.errno is not None:
        return exc.errno
    match = _ARROW_ERRNO.search(str(exc))
    if match:
        return int(match[1])
    return errno.ENOSPC if _SHORT_WRITE.match(str(exc)) else None


def is_write_error(exc: OSError) -> bool:
    """True for the refusals of ``WRITE_ERRNOS``: the user's to fix, reported in one line."""
    return errno_of(exc) in WRITE_ERRNOS


def write_error(path: Path, exc: OSError, what: str = "") -> ArtefactError:
    """The one-line error of a write to ``path`` that the file system refused."""
    code = errno_of(exc) or 0
    reason = exc.strerror or (os.strerror(code) if code else type(exc).__name__)
    hint = _HINTS.get(code, "")
    return ArtefactError(f"{path}: cannot write {what or path.name} ({reason})" + (f"; {hint}" if hint else ""))


def file_system_error(exc: OSError) -> ArtefactError:
    """The one-line error of an :class:`OSError` of ``WRITE_ERRNOS`` raised outside the artefact writers."""
    code = errno_of(exc) or 0
    where = exc.filename if exc.filename is not None else "vtslam"
    reason = exc.strerror or (os.strerror(code) if code else str(exc))
    hint = _HINTS.get(code, "")
    return ArtefactError(f"{where}: {reason}" + (f"; {hint}" if hint else ""))
