"""Atomic output files: write to a temporary file beside the target, then rename.

A failed or interrupted write leaves neither a partial nor an empty output (the
contract's rule for every file the CLI writes).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path


@contextlib.contextmanager
def atomic_path(path):
    """Yield a temporary path in ``path``'s folder (same suffix); on success it
    gets the permissions a plain ``open()`` would give (mkstemp makes 0600) and
    replaces ``path``; on any error it is removed and the error re-raised.

    Raises FileNotFoundError when the folder does not exist.
    """
    path = os.fspath(path)
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise FileNotFoundError(f"{path}: folder {d} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=".mc-", suffix=Path(path).suffix, dir=d)
    os.close(fd)
    try:
        yield tmp
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def write_text(path, text: str) -> None:
    """Write ``text`` to ``path`` atomically."""
    with atomic_path(path) as tmp, open(tmp, "w") as f:
        f.write(text)
