"""Files written whole: through a temporary file in the same folder and a rename, so that a
reader (another process, a crash) never sees half of one; and TOML files read with a one-line
error naming the file."""

from __future__ import annotations

import os
import tempfile
import tomllib
from pathlib import Path
from typing import Any


def read_toml(file: Path, what: str, error: type[Exception]) -> dict[str, Any]:
    """The TOML table of ``file`` (a ``what`` file, for the messages), or ``error`` with one
    line: the file is missing, unreadable or not TOML."""
    try:
        return tomllib.loads(file.read_text())
    except FileNotFoundError:
        raise error(f"{file}: {what} file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{file}: cannot read {what} file ({exc})") from None
    except tomllib.TOMLDecodeError as exc:
        raise error(f"{file}: invalid TOML: {exc}") from None


def write_text_atomic(text: str, file: str | Path) -> Path:
    """Write ``text`` to ``file`` through a temporary file and a rename (no half-written file)."""
    file = Path(file)
    file.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{file.name}.", suffix=".tmp", dir=file.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600 files; give the usual permissions
        os.replace(tmp, file)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return file
