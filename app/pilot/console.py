"""The admin's side of a pilot, driven through the console's own pages and forms.

Everything an admin does in the dashboard, the pilot does the same way: it logs in on the login
page, finds each form on the page that shows it, and submits it. So a pilot tests the console a
researcher will use, and works against any Explicable server the admin can log in to.
"""

from __future__ import annotations

import io
import re
import zipfile
from pathlib import Path

from app.pilot.browser import FormBrowser, Page, PilotHTTPError

__all__ = ["AdminConsole", "zip_package"]

_VERSION_PATH = re.compile(r"/human-models/(\d+)$")


def zip_package(folder: Path) -> bytes:
    """A study package folder as the zip the console's import form takes (files only, sorted)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(p for p in folder.rglob("*") if p.is_file() and "__pycache__" not in p.parts):
            archive.write(path, f"{folder.name}/{path.relative_to(folder).as_posix()}")
    return buffer.getvalue()


class AdminConsole:
    """One logged-in console session."""

    def __init__(self, browser: FormBrowser) -> None:
        self.browser = browser

    def login(self, email: str, password: str) -> Page:
        page = self.browser.get("/admin/login")
        page = self.browser.submit(page, page.form("/admin/login"), {"email": email, "password": password})
        if page.path.endswith("/login"):
            raise PilotHTTPError(f"could not log in to the console as {email}: check the account and password")
        return page

    def has_study(self, slug: str) -> bool:
        return f'href="/admin/studies/{slug}"' in self.browser.get("/admin").text

    def import_package(self, folder: Path) -> Page:
        page = self.browser.get("/admin")
        return self.browser.submit(page, page.form("/admin/import"),
                                   files={"package": (f"{folder.name}.zip", zip_package(folder), "application/zip")})

    def dashboard(self, slug: str) -> Page:
        return self.browser.get(f"/admin/studies/{slug}")

    def switch_phase(self, slug: str, phase: str) -> None:
        """Make `phase` the study's current phase (the dashboard's form toggles it)."""
        page = self.dashboard(slug)
        form = page.form(f"/studies/{slug}/phase")
        if form.hidden.get("phase") == phase:
            self.browser.submit(page, form)

    def approve_human_model(self, slug: str) -> int:
        """Approve the human model the collected answers imply, as reviewed on its page; the new
        version's number."""
        page = self.browser.get(f"/admin/studies/{slug}/human-model")
        page = self.browser.submit(page, page.form(f"/studies/{slug}/human-model"))
        found = _VERSION_PATH.search(page.path)
        if found is None:
            raise PilotHTTPError(f"approving the human model of {slug} did not lead to a version page ({page.url})")
        return int(found.group(1))

    def export(self, slug: str, *, phase: str | None = None) -> bytes:
        return self.browser.download(f"/admin/studies/{slug}/export", params={"phase": phase} if phase else None)
