"""Run folders: `logs/YYYYMMDD-HHMMSS-NAME/` with a metadata file and one log per vehicle."""

from __future__ import annotations

import json
import re
from datetime import datetime
from pathlib import Path
from typing import Any

METADATA = "metadata.json"


def safe_name(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "run"


def create_run_folder(logs_dir: str | Path, name: str, when: datetime | None = None) -> Path:
    """A new, empty run folder; a suffix keeps two runs in the same second apart."""
    when = when or datetime.now()
    base = Path(logs_dir) / f"{when:%Y%m%d-%H%M%S}-{safe_name(name)}"
    folder, n = base, 1
    while True:
        try:
            folder.mkdir(parents=True)
            return folder
        except FileExistsError:
            n += 1
            folder = base.with_name(f"{base.name}-{n}")


def write_metadata(folder: Path, metadata: dict[str, Any]) -> None:
    (folder / METADATA).write_text(json.dumps(metadata, indent=2, sort_keys=True) + "\n")


def read_metadata(folder: Path, notes: list[str] | None = None) -> dict[str, Any]:
    """The run's metadata; {} when it has none. A damaged file (cut short by a full disk,
    not JSON) raises ValueError, or with `notes` is described there and gives {}."""
    path = Path(folder) / METADATA
    if not path.is_file() or path.is_symlink():
        return {}
    try:
        meta = json.loads(path.read_text(encoding="utf-8", errors="replace"))
        if not isinstance(meta, dict):
            raise ValueError("not a JSON object")
    except (OSError, ValueError) as exc:
        if notes is None:
            raise ValueError(f"{path}: {exc}") from None
        notes.append(f"{path}: damaged, shown without it ({exc})")
        return {}
    return meta


def list_runs(logs_dir: str | Path) -> list[Path]:
    """Run folders under logs_dir, newest first."""
    root = Path(logs_dir)
    if not root.is_dir():
        return []
    return sorted((p for p in root.iterdir() if p.is_dir()), key=lambda p: p.name, reverse=True)


def log_files(folder: Path) -> list[Path]:
    """The `.txt` files of a run folder: regular files, never a symlink planted there."""
    return sorted(p for p in Path(folder).glob("*.txt") if p.is_file() and not p.is_symlink())
