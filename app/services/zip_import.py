"""Unpack an uploaded study package (.zip) safely, then import it exactly as `study import` does.

Every entry is checked before anything is written: its path must stay inside the package (no
absolute path, no `..`, no drive or backslash), it must not be a symlink or a device, it must not
be encrypted, no name may appear twice, and the package must respect the limits on the number
of files, the size of one file and the total size. Sizes are enforced while inflating too, since
a zip's directory can lie about them. A refusal names the rule and the entry. Only then is the
package loaded and validated (`planner.study.load_study`, the CLI's checks and messages) and
imported in one transaction: on any refusal nothing is imported.

The package may hold its files at the top (`study.toml` beside `robot.pddl`), or inside one
folder; the study's slug is that folder's name, else the zip's name without `.zip`.
"""

from __future__ import annotations

import dataclasses
import re
import stat
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import IO

from sqlalchemy.orm import Session

from app.db import run_write
from app.errors import InvalidInput
from app.services.importer import ImportResult, import_package, load_package
from planner.errors import PlannerError

MAX_FILES = 2000
MAX_FILE_BYTES = 10 * 1024 * 1024
MAX_TOTAL_BYTES = 50 * 1024 * 1024
_SLUG = re.compile(r"^[a-z0-9][a-z0-9_-]{0,99}$")
_CHUNK = 64 * 1024


class PackageRefused(InvalidInput):
    """An uploaded package broke one of the rules; nothing was imported."""

    title = "Package not imported"

    def __init__(self, upload: str, entry: str | None, rule: str) -> None:
        where = f"{upload}: {entry}" if entry else upload
        super().__init__(f"{where}: {rule}. Nothing was imported.")
        self.entry = entry
        self.rule = rule


@dataclass(frozen=True)
class Limits:
    files: int = MAX_FILES
    file_bytes: int = MAX_FILE_BYTES
    total_bytes: int = MAX_TOTAL_BYTES


def _entry_path(upload: str, info: zipfile.ZipInfo) -> PurePosixPath:
    name = info.filename
    if "\\" in name or "\x00" in name:
        raise PackageRefused(upload, name, "path leaves the package (backslashes and NUL are not allowed in names)")
    path = PurePosixPath(name)
    if path.is_absolute() or re.match(r"^[A-Za-z]:", name):
        raise PackageRefused(upload, name, "path leaves the package (absolute paths are not allowed)")
    if any(part == ".." for part in path.parts):
        raise PackageRefused(upload, name, "path leaves the package ('..' is not allowed)")
    return path


def _check_kind(upload: str, info: zipfile.ZipInfo) -> None:
    mode = info.external_attr >> 16
    if stat.S_ISLNK(mode):
        raise PackageRefused(upload, info.filename, "symbolic links are not allowed")
    # Zips made on Windows or by writestr() carry permission bits only (no file type): plain files.
    if stat.S_IFMT(mode) not in (0, stat.S_IFREG, stat.S_IFDIR):
        raise PackageRefused(upload, info.filename, "only plain files and folders are allowed")
    if info.flag_bits & 0x1:
        raise PackageRefused(upload, info.filename, "encrypted entries are not allowed")


def check_entries(upload: str, archive: zipfile.ZipFile, limits: Limits) -> list[tuple[zipfile.ZipInfo, PurePosixPath]]:
    """Every entry with its checked relative path; raises `PackageRefused` at the first rule broken."""
    entries = archive.infolist()
    files = [i for i in entries if not i.is_dir()]
    if len(files) > limits.files:
        raise PackageRefused(upload, None, f"too many files ({len(files)}; at most {limits.files})")
    seen: set[str] = set()
    total = 0
    checked = []
    for info in entries:
        path = _entry_path(upload, info)
        _check_kind(upload, info)
        key = path.as_posix().rstrip("/").lower()
        if key in seen:
            raise PackageRefused(upload, info.filename, "the same name appears twice")
        seen.add(key)
        if not info.is_dir():
            if info.file_size > limits.file_bytes:
                raise PackageRefused(upload, info.filename, f"file too large ({info.file_size} bytes; at most "
                                     f"{limits.file_bytes} per file)")
            total += info.file_size
            if total > limits.total_bytes:
                raise PackageRefused(upload, info.filename, f"package too large (over {limits.total_bytes} bytes "
                                     "unpacked)")
        checked.append((info, path))
    return checked


def _extract(upload: str, archive: zipfile.ZipFile, entries: list[tuple[zipfile.ZipInfo, PurePosixPath]],
             target: Path, limits: Limits) -> None:
    total = 0
    for info, path in entries:
        destination = target.joinpath(*path.parts)
        if not destination.resolve().is_relative_to(target.resolve()):
            raise PackageRefused(upload, info.filename, "path leaves the package")
        if info.is_dir():
            destination.mkdir(parents=True, exist_ok=True)
            continue
        destination.parent.mkdir(parents=True, exist_ok=True)
        written = 0
        with archive.open(info) as source, open(destination, "xb") as out:
            while chunk := source.read(_CHUNK):
                written += len(chunk)
                total += len(chunk)
                if written > limits.file_bytes:
                    raise PackageRefused(upload, info.filename, f"file too large (more than {limits.file_bytes} "
                                         "bytes once inflated)")
                if total > limits.total_bytes:
                    raise PackageRefused(upload, info.filename, f"package too large (over {limits.total_bytes} "
                                         "bytes unpacked)")
                out.write(chunk)


def _package_root(upload: str, folder: Path) -> Path:
    """The folder holding study.toml: the top of the zip, or its one folder."""
    if (folder / "study.toml").is_file():
        return folder
    children = [c for c in folder.iterdir() if c.name != "__MACOSX"]
    if len(children) == 1 and children[0].is_dir() and (children[0] / "study.toml").is_file():
        return children[0]
    raise PackageRefused(upload, "study.toml", "missing: a study package has study.toml at its top or in "
                         "its one folder")


def load_zip(stream: IO[bytes], upload: str, *, limits: Limits | None = None):  # type: ignore[no-untyped-def]
    """The validated package (a `planner.study.Study`) of the zip in `stream`.

    Errors of the package itself are the CLI importer's, with the temporary folder replaced by the
    upload's name, so the message names the file inside the zip.
    """
    limits = limits or Limits()
    name = PurePosixPath(upload.replace("\\", "/")).name or "package.zip"
    stem = name[:-4] if name.lower().endswith(".zip") else name
    with tempfile.TemporaryDirectory(prefix="explicable-upload-") as tmp:
        try:
            archive = zipfile.ZipFile(stream)
        except zipfile.BadZipFile:
            raise PackageRefused(name, None, "not a zip file") from None
        with archive:
            entries = check_entries(name, archive, limits)
            slug_guess = stem.lower()
            top = Path(tmp) / (slug_guess if _SLUG.match(slug_guess) else "package")
            top.mkdir()
            try:
                _extract(name, archive, entries, top, limits)
            except (zipfile.BadZipFile, EOFError, OSError) as error:
                raise PackageRefused(name, None, f"the zip is damaged ({error})") from None
        root = _package_root(name, top)
        if not _SLUG.match(root.name):
            raise PackageRefused(name, root.name, "the study's folder name must be lower-case letters, digits, "
                                 "'-' or '_' (it becomes the study's link /s/NAME)")
        try:
            package = load_package(root)
        except PlannerError as error:
            raise InvalidInput(str(error).replace(str(top) + "/", f"{name}:").replace(str(top), name)
                               + " Nothing was imported.") from None
        # Stored as where the package came from; the temporary folder is gone after this.
        return dataclasses.replace(package, root=Path(f"upload:{name}"))



def import_zip(session: Session, *, stream: IO[bytes], filename: str, limits: Limits | None = None) -> ImportResult:
    """Check, unpack, validate and import an uploaded package in one transaction."""
    package = load_zip(stream, filename, limits=limits)
    return run_write(session, lambda s: import_package(s, package))
