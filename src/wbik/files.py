"""Output files written whole or not at all.

Every file wbik writes (trajectories, summaries, plots, replays, SRDFs) goes to a temporary
file beside its target and is renamed into place once complete (``os.replace`` is atomic on
one file system): an interrupted run, a full device or a crash leaves the previous file
untouched, never a truncated one, and two runs writing one path leave one complete file.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import WbikError

_UMASK = os.umask(0)  # read once (setting it is the only way), then put back
os.umask(_UMASK)


def check_writable(path: str | Path, what: str = "output") -> Path:
    """A clear error now, before any work, if ``path`` cannot be written: its folder is
    missing or not a folder, a folder is in its way, or the folder does not let us create a
    file there."""
    path = Path(path)
    folder = path.parent if str(path.parent) else Path(".")
    if path.is_dir():
        raise WbikError(f"{what} {path}: a folder is in the way")
    if not folder.exists():
        raise WbikError(f"{what} {path}: the folder {folder} does not exist")
    if not folder.is_dir():
        raise WbikError(f"{what} {path}: {folder} is not a folder")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=f".{path.name}.", suffix=".check"):
            pass
    except OSError as exc:
        raise WbikError(f"{what} {path}: cannot write in {folder}: {exc.strerror}") from None
    return path


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """A temporary path beside ``path`` (same suffix, so writers that go by it still do) to
    write to; renamed onto ``path`` when the block ends without error, removed otherwise. A
    write that fails for want of space or permission is a WbikError (the target untouched)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent if str(path.parent) else ".",
                               prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}")
    os.close(fd)
    tmp = Path(tmp)
    os.chmod(tmp, 0o666 & ~_UMASK)  # as open() would have made it, not mkstemp's 0600
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as exc:
        raise WbikError(f"cannot write {path}: {exc.strerror or exc} (the previous file, if "
                        "any, is untouched)") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def write_text(path: str | Path, text: str) -> None:
    """``text`` to ``path``, atomically (UTF-8)."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
