"""Reading the files of a study package: UTF-8 text, TOML, and tables checked key by key.

Every fault is a `StudyError` that names the file (and the table or key), because a researcher
fixing a package needs to know where to look; an unknown key is an error, not ignored, so that a
misspelt setting never silently falls back to its default.
"""

from __future__ import annotations

import io
import tomllib
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from planner.errors import StudyError


def read_text(path: Path) -> str:
    """The file's text; missing, unreadable and non-UTF-8 files are `StudyError`s naming it."""
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise StudyError(f"{path}: missing (every study needs it)") from None
    except UnicodeDecodeError:
        raise StudyError(f"{path}: not UTF-8 text") from None
    except OSError as exc:
        raise StudyError(f"{path}: cannot read ({exc.strerror})") from None


def parse_toml(text: str, path: Path) -> dict[str, Any]:
    """`text` as TOML (tables keep the file's key order); a syntax error names file, line, column."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{path}: {exc}") from None


def no_unknown_keys(table: Mapping[str, Any], allowed: set[str], where: str) -> None:
    """Refuse keys outside `allowed`, listing what is allowed."""
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise StudyError(f"{where}: unknown key(s) {', '.join(unknown)} (allowed: {', '.join(sorted(allowed))})")


def string_value(table: Mapping[str, Any], key: str, where: Path | str, required: bool = False) -> str:
    """`table[key]` stripped; "" when absent and not `required`."""
    value = table.get(key)
    if value is None:
        if required:
            raise StudyError(f"{where}: '{key}' is required")
        return ""
    if not isinstance(value, str) or (required and not value.strip()):
        raise StudyError(f"{where}: '{key}' must be a non-empty string")
    return value.strip()


def zip_folder(folder: Path) -> bytes:
    """The package folder's files as a zip, each under `<folder name>/` (sorted, no caches): what
    the console's import form takes and what a study version keeps of its package."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
            archive.write(path, f"{folder.name}/{path.relative_to(folder).as_posix()}")
    return buffer.getvalue()
