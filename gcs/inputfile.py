"""Files a user names as input (experiments, waypoint lists): read whole, so only a regular
file of bounded size is opened. A FIFO would hang the reader and a device such as /dev/zero
would fill memory, so both are refused before they are opened."""

from __future__ import annotations

import stat
from pathlib import Path

UTF8_BOM = b"\xef\xbb\xbf"


class InputFileError(ValueError):
    """Why the file was not read (its path is the caller's to add)."""


def read_input_file(path: Path, max_bytes: int) -> bytes:
    """The file's bytes, without a leading UTF-8 byte-order mark (editors on Windows write
    one)."""
    try:
        info = path.stat()
        if not stat.S_ISREG(info.st_mode):
            raise InputFileError("not a regular file (a folder, FIFO or device)")
        if info.st_size > max_bytes:
            raise InputFileError(f"the file has {info.st_size} bytes; at most {max_bytes} are read")
        with open(path, "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as exc:
        raise InputFileError(f"cannot read the file ({exc.strerror})") from None
    if len(data) > max_bytes:  # grew since stat
        raise InputFileError(f"the file has more than {max_bytes} bytes")
    return data.removeprefix(UTF8_BOM)
