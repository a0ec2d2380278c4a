"""Storing learned models so that only models this installation wrote are ever unpickled.

A stored model is two byte strings: the pickle of the estimator and a JSON metadata document
that records the pickle's sha256 and an HMAC-SHA256 signature (over the canonical JSON of the
rest of the document) under the installation's key. Pickles run code when loaded, so `verify`
checks the format, the digest and the signature BEFORE anything is unpickled, and refuses
anything else with a `ModelError`; only a `VerifiedModel` can be unpickled.

Where the bytes live is the caller's choice: a model folder (`model.pkl` + `metadata.json`,
written atomically, never clobbering other files: `write_folder`, `read_folder`), one byte
string (`StoredModel.to_bytes`, a zip of the same two files, for a database row or a download),
or the two parts as they are. What the metadata says about the model (features, scores, ...)
is `planner.learning`'s business; this module only seals and checks.

The key is `EXPLICABLE_MODEL_KEY` (any string) if set, else the file named by
`EXPLICABLE_MODEL_KEY_FILE`, else `~/.config/explicable/model.key`, created (0600, 32 random
bytes) the first time a model is sealed.
"""

from __future__ import annotations

import hashlib
import hmac
import io
import json
import os
import pickle
import secrets
import tempfile
import zipfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.errors import ModelError

__all__ = [
    "KEY_ENV", "KEY_FILE_ENV", "METADATA_FILE", "MODEL_FILE", "MODEL_FORMAT", "MODEL_FORMAT_VERSION",
    "ModelTargetExists", "StoredModel", "VerifiedModel", "check_target", "key_id", "platform_key",
    "read_folder", "seal", "verify", "write_folder",
]

MODEL_FORMAT = "explicable-model"
MODEL_FORMAT_VERSION = 1
MODEL_FILE = "model.pkl"
METADATA_FILE = "metadata.json"
KEY_ENV = "EXPLICABLE_MODEL_KEY"
KEY_FILE_ENV = "EXPLICABLE_MODEL_KEY_FILE"
# Fixed member timestamp: the same model gives the same bytes (zip's earliest date).
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


class ModelTargetExists(ModelError):
    """The target folder holds a model already and replacing it was not asked for."""

    def __init__(self, folder: Path) -> None:
        super().__init__(f"{folder}: folder exists and is not empty (pass overwrite=True to replace a model)")
        self.folder = folder


@dataclass(frozen=True)
class StoredModel:
    """A model as stored: the pickle and its signed metadata document, with the names to report
    them under (file paths for a folder; whatever tells the user where the bytes came from)."""

    pickle: bytes = field(repr=False)
    metadata: bytes
    pickle_source: str = MODEL_FILE
    metadata_source: str = METADATA_FILE

    def to_bytes(self) -> bytes:
        """One byte string: a zip holding `model.pkl` and `metadata.json` (deterministic)."""
        out = io.BytesIO()
        with zipfile.ZipFile(out, "w", zipfile.ZIP_STORED) as archive:
            for name, data in ((METADATA_FILE, self.metadata), (MODEL_FILE, self.pickle)):
                archive.writestr(zipfile.ZipInfo(name, _ZIP_TIME), data)
        return out.getvalue()

    @classmethod
    def from_bytes(cls, data: bytes, source: str) -> StoredModel:
        """The inverse of `to_bytes`; `source` names the bytes in error messages."""
        try:
            with zipfile.ZipFile(io.BytesIO(data)) as archive:
                names = sorted(archive.namelist())
                if names != sorted((MODEL_FILE, METADATA_FILE)):
                    raise ModelError(f"{source}: not a stored model (holds {names}, expected {MODEL_FILE} "
                                     f"and {METADATA_FILE})")
                return cls(archive.read(MODEL_FILE), archive.read(METADATA_FILE),
                           f"{source}:{MODEL_FILE}", f"{source}:{METADATA_FILE}")
        except zipfile.BadZipFile as exc:
            raise ModelError(f"{source}: not a stored model ({exc})") from None


@dataclass(frozen=True)
class VerifiedModel:
    """A stored model whose digest and signature checked out: safe to unpickle."""

    document: dict[str, Any]        # the metadata, without its signature
    stored: StoredModel = field(repr=False)

    def unpickle(self) -> Any:
        """The estimator (the platform wrote these bytes: `verify` checked)."""
        return pickle.loads(self.stored.pickle)


# ---------------------------------------------------------------------------------------- keys

def _key_path() -> Path:
    override = os.environ.get(KEY_FILE_ENV)
    return Path(override) if override else Path.home() / ".config" / "explicable" / "model.key"


def platform_key(*, create: bool) -> bytes:
    """The key models are signed with (see the module docstring); `create` makes the key file."""
    env = os.environ.get(KEY_ENV)
    if env:
        return env.encode("utf-8")
    path = _key_path()
    try:
        return bytes.fromhex(path.read_text(encoding="ascii").strip())
    except FileNotFoundError:
        if not create:
            raise ModelError(f"no model key at {path} (nor ${KEY_ENV}): this installation has never "
                             "written a model, so it cannot have written this one") from None
    except (OSError, ValueError) as exc:
        raise ModelError(f"{path}: unreadable model key ({exc})") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    key = secrets.token_bytes(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(key.hex() + "\n")
    return key


def key_id(key: bytes) -> str:
    """A public name of a key (which installation signed a model), revealing nothing of it."""
    return hashlib.sha256(b"explicable-model-key-id\0" + key).hexdigest()[:16]


def _canonical(d: Mapping[str, Any]) -> bytes:
    return json.dumps(d, sort_keys=True, separators=(",", ":"), ensure_ascii=True).encode("ascii")


def _sign(body: Mapping[str, Any], key: bytes) -> str:
    return hmac.new(key, _canonical(body), hashlib.sha256).hexdigest()


# ---------------------------------------------------------------------------------------- seal, verify

def seal(estimator: Any, metadata: Mapping[str, Any], *, key: bytes | None = None) -> StoredModel:
    """Pickle `estimator` and sign `metadata` (JSON-able; gets `format`, `format_version`,
    `model_file`, `model_sha256` and `signature`) under `key` (default: the platform key)."""
    blob = pickle.dumps(estimator, protocol=pickle.HIGHEST_PROTOCOL)
    body = ({"format": MODEL_FORMAT} | dict(metadata) | {"format_version": MODEL_FORMAT_VERSION}
            | {"model_file": MODEL_FILE, "model_sha256": hashlib.sha256(blob).hexdigest()})
    signing_key = key if key is not None else platform_key(create=True)
    document = body | {"signature": {"algorithm": "hmac-sha256", "key_id": key_id(signing_key),
                                     "value": _sign(body, signing_key)}}
    return StoredModel(blob, (json.dumps(document, indent=2) + "\n").encode("utf-8"))


def verify(stored: StoredModel, *, key: bytes | None = None) -> VerifiedModel:
    """Check, in order: the metadata is this format and version; the pickle's sha256 is the
    recorded one; the signature verifies under `key` (default: the platform key). Nothing is
    unpickled here."""
    meta, blob = stored.metadata_source, stored.pickle_source
    try:
        document = json.loads(stored.metadata.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ModelError(f"{meta}: unreadable model metadata ({exc})") from None
    if not isinstance(document, dict) or document.get("format") != MODEL_FORMAT:
        raise ModelError(f"{meta}: not an explicable model (format {document.get('format')!r})"
                         if isinstance(document, dict) else f"{meta}: not an explicable model")
    if document.get("format_version") != MODEL_FORMAT_VERSION:
        raise ModelError(f"{meta}: model format version {document.get('format_version')!r}, this "
                         f"platform reads version {MODEL_FORMAT_VERSION}")
    signature = document.pop("signature", None)
    if document.get("model_sha256") != hashlib.sha256(stored.pickle).hexdigest():
        raise ModelError(f"{blob}: is not the pickle this model's metadata records (sha256 "
                         "differs): refusing to load a modified or foreign file")
    if not isinstance(signature, dict) or signature.get("algorithm") != "hmac-sha256":
        raise ModelError(f"{meta}: unsigned model: refusing to load it")
    signing_key = key if key is not None else platform_key(create=False)
    if not hmac.compare_digest(str(signature.get("value", "")), _sign(document, signing_key)):
        if signature.get("key_id") != key_id(signing_key):
            raise ModelError(f"{meta}: signed by another installation (key id "
                             f"{signature.get('key_id')}, this one is {key_id(signing_key)}): "
                             "refusing to load a model this platform did not write")
        raise ModelError(f"{meta}: signature does not verify: the metadata was modified")
    return VerifiedModel(document, stored)


# ---------------------------------------------------------------------------------------- folders

def check_target(path: str | Path, *, overwrite: bool = False) -> Path:
    """Raise `ModelError` unless `write_folder(path, ..., overwrite=overwrite)` may write there
    (`ModelTargetExists` when only `overwrite` is missing). Call it before a long training run,
    so the run is not wasted."""
    folder = Path(path)
    if folder.exists():
        if not folder.is_dir():
            raise ModelError(f"{folder}: exists and is not a folder")
        existing = {p.name for p in folder.iterdir()}
        if existing and not overwrite:
            raise ModelTargetExists(folder)
        if existing - {MODEL_FILE, METADATA_FILE}:
            raise ModelError(f"{folder}: holds files other than a model's; refusing to write there")
    return folder


def write_folder(path: str | Path, stored: StoredModel, *, overwrite: bool = False) -> Path:
    """Write `stored` as a model folder and return its path.

    An existing non-empty folder is only replaced with `overwrite=True`, and then only if it is
    itself a model folder (nothing else is ever deleted). Files are written beside their final
    names and renamed into place, so a crash leaves no half-written model behind.
    """
    folder = check_target(path, overwrite=overwrite)
    folder.mkdir(parents=True, exist_ok=True)
    _atomic_write(folder / MODEL_FILE, stored.pickle)
    _atomic_write(folder / METADATA_FILE, stored.metadata)
    return folder


def read_folder(path: str | Path) -> StoredModel:
    """The stored model in a model folder (or the folder of one of its two files)."""
    folder = Path(path)
    if folder.is_file() and folder.name in (MODEL_FILE, METADATA_FILE):
        folder = folder.parent
    meta_path, blob_path = folder / METADATA_FILE, folder / MODEL_FILE
    if not folder.is_dir():
        raise ModelError(f"{folder}: no such model folder")
    try:
        metadata = meta_path.read_bytes()
        blob = blob_path.read_bytes()
    except FileNotFoundError as exc:
        raise ModelError(f"{exc.filename}: missing; a model folder holds {MODEL_FILE} and "
                         f"{METADATA_FILE}") from None
    except OSError as exc:
        raise ModelError(f"{meta_path}: unreadable model ({exc})") from None
    return StoredModel(blob, metadata, str(blob_path), str(meta_path))


def _atomic_write(target: Path, data: bytes) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", dir=target.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
