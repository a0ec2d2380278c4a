"""Importing a study package as a zip from the console: a path-traversal entry, a symlink and an
oversized file are each refused with their own message and nothing is imported; a faulty package
gets the CLI importer's message; a good one becomes a study."""

from __future__ import annotations

import html
import io
import stat
import zipfile
from pathlib import Path

import pytest
from admin_support import create_account, form_token, logged_in
from fastapi.testclient import TestClient
from sqlalchemy import func, select
from sqlalchemy.orm import Session

from app.config import Settings
from app.db import make_engine
from app.models import Plan, Study, StudyVersion
from app.services import zip_import
from app.services.zip_import import Limits, PackageRefused, load_zip

DELIVERY = Path(__file__).resolve().parents[2] / "studies" / "delivery"


def package_zip(*, extra: list[tuple[zipfile.ZipInfo | str, bytes]] = (), folder: str = "delivery",
                skip: str | None = None) -> bytes:
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(DELIVERY.rglob("*")):
            rel = path.relative_to(DELIVERY).as_posix()
            if path.is_file() and rel != skip:
                archive.write(path, f"{folder}/{rel}" if folder else rel)
        for info, data in extra:
            archive.writestr(info, data)
    return out.getvalue()


def symlink_entry(name: str, target: str) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(name)
    info.external_attr = (stat.S_IFLNK | 0o777) << 16
    return info


@pytest.fixture
def admin(settings: Settings, client: TestClient) -> TestClient:
    create_account(settings, "admin@example.org", "admin")
    return logged_in(client.app, "admin@example.org")


def upload(admin: TestClient, data: bytes, name: str = "delivery.zip"):  # type: ignore[no-untyped-def]
    return admin.post("/admin/import", data={"csrf": form_token(admin)},
                      files={"package": (name, data, "application/zip")})


def stored(settings: Settings) -> tuple[int, int, int]:
    engine = make_engine(settings)
    with Session(engine) as s:
        counts = tuple(s.scalar(select(func.count()).select_from(m)) or 0 for m in (Study, StudyVersion, Plan))
    engine.dispose()
    return counts  # type: ignore[return-value]


BAD = {
    "traversal": ([("delivery/../../evil.txt", b"x")], "delivery/../../evil.txt: path leaves the package ('..' is "
                                                         "not allowed)"),
    "absolute": ([("/etc/evil.txt", b"x")], "/etc/evil.txt: path leaves the package (absolute paths"),
    "symlink": ([(symlink_entry("delivery/plans/link.plan", "/etc/passwd"), b"/etc/passwd")],
                "delivery/plans/link.plan: symbolic links are not allowed"),
    "oversized": ([("delivery/plans/huge.plan", b"(a)\n" * (3 * 1024 * 1024))],
                  "delivery/plans/huge.plan: file too large (12582912 bytes; at most 10485760 per file)"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_each_unsafe_entry_is_refused_with_its_own_message_and_nothing_is_imported(
        case: str, settings: Settings, admin: TestClient) -> None:
    entries, message = BAD[case]
    response = upload(admin, package_zip(extra=entries))
    assert response.status_code == 422, response.text
    text = html.unescape(response.text)
    assert message in text and "Nothing was imported" in text
    assert stored(settings) == (0, 0, 0)


def test_the_messages_differ_per_rule() -> None:
    messages = set()
    for entries, _ in BAD.values():
        with pytest.raises(PackageRefused) as refused:
            load_zip(io.BytesIO(package_zip(extra=entries)), "delivery.zip")
        messages.add(refused.value.rule.split(" (")[0])
    assert messages == {"path leaves the package", "symbolic links are not allowed", "file too large"}


def test_the_file_count_and_total_size_limits_and_a_lying_directory() -> None:
    data = package_zip()
    with pytest.raises(PackageRefused, match="too many files"):
        load_zip(io.BytesIO(data), "delivery.zip", limits=Limits(files=5))
    with pytest.raises(PackageRefused, match="package too large"):
        load_zip(io.BytesIO(data), "delivery.zip", limits=Limits(total_bytes=50_000))
    with pytest.raises(PackageRefused, match="not a zip file"):
        load_zip(io.BytesIO(b"PK not really"), "delivery.zip")


def test_a_faulty_package_gets_the_cli_importers_message_naming_the_file(settings: Settings,
                                                                         admin: TestClient) -> None:
    response = upload(admin, package_zip(skip="robot.pddl"))
    assert response.status_code == 422
    assert "delivery.zip:delivery/robot.pddl: missing (every study needs it)" in response.text
    assert "/tmp/" not in response.text
    assert stored(settings) == (0, 0, 0)


def test_a_good_package_is_imported_flat_or_in_a_folder(settings: Settings, admin: TestClient) -> None:
    response = upload(admin, package_zip())
    assert response.status_code == 200 and "Imported <strong>delivery</strong>: created" in response.text
    studies, versions, plans = stored(settings)
    assert (studies, versions) == (1, 1) and plans == len(list((DELIVERY / "plans").glob("*.plan")))
    again = upload(admin, package_zip(folder=""), name="delivery.zip")
    assert "unchanged" in again.text and stored(settings) == (1, 1, plans)
    engine = make_engine(settings)
    with Session(engine) as s:
        assert s.scalar(select(StudyVersion.source_path)) == "upload:delivery.zip"
    engine.dispose()


def test_import_zip_is_all_or_nothing_in_the_service(settings: Settings) -> None:
    from app.db import make_session_factory

    engine = make_engine(settings)
    with make_session_factory(engine)() as session, pytest.raises(PackageRefused):
        zip_import.import_zip(session, stream=io.BytesIO(package_zip(extra=BAD["symlink"][0])),
                              filename="delivery.zip")
    engine.dispose()
    assert stored(settings) == (0, 0, 0)


def test_the_cli_imports_a_zip_with_the_same_checks(settings: Settings, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from app.cli import cli

    env = {"DATABASE_URL": settings.database_url, "ENVIRONMENT": "test", "SECRET_KEY": settings.secret_key}
    bad = tmp_path / "delivery.zip"
    bad.write_bytes(package_zip(extra=BAD["symlink"][0]))
    result = CliRunner().invoke(cli, ["study", "import", str(bad)], env=env)
    assert result.exit_code == 2 and BAD["symlink"][1] in result.stderr and stored(settings) == (0, 0, 0)
    bad.write_bytes(package_zip())
    result = CliRunner().invoke(cli, ["study", "import", str(bad), "--json"], env=env)
    assert result.exit_code == 0 and '"created"' in result.stdout and stored(settings)[0] == 1
