"""The admin's side of a pilot, driven through the console's own pages and forms.

Everything an admin does in the dashboard, the pilot does the same way: it logs in on the login
page, finds each form on the page that shows it, and submits it. So a pilot tests the console a
researcher will use, and works against any Explicable server the admin can log in to.
"""

from __future__ import annotations

import re
import time
from pathlib import Path
from collections.abc import Callable
from typing import Any

from app.pilot.browser import FormBrowser, Page, PilotHTTPError
from planner.package_files import zip_folder

__all__ = ["AdminConsole"]

_VERSION_PATH = re.compile(r"/human-models/(\d+)$")
_JOB_PATH = re.compile(r"^/admin/jobs/(\d+)$")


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
                                   files={"package": (f"{folder.name}.zip", zip_folder(folder), "application/zip")})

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

    # --- the loop: retrain, approve a model, generate, publish (the "Models and plans" page) -----

    def loop_page(self, slug: str) -> Page:
        return self.browser.get(f"/admin/studies/{slug}/loop")

    def _start(self, slug: str, form: str, fields: dict[str, str]) -> int:
        page = self.loop_page(slug)
        page = self.browser.submit(page, page.form(f"/studies/{slug}/{form}"), fields)
        found = _JOB_PATH.search(page.path)
        if found is None:
            raise PilotHTTPError(f"starting {form} on {slug} did not lead to a job page ({page.url})")
        return int(found.group(1))

    def retrain(self, slug: str, *, algorithm: str | None = None) -> int:
        """Start retraining from the training phase's labels; the job's number."""
        return self._start(slug, "retrain", {"algorithm": algorithm or "best", "phase": "train"})

    def generate(self, slug: str, *, time_limit: float) -> int:
        """Start generation on every test problem with the approved model; the job's number."""
        return self._start(slug, "generate", {"time_limit": f"{time_limit:g}"})

    def job(self, job_id: int) -> dict[str, Any]:
        """The job as its page shows it (the page's `job-json` data: status, progress, result)."""
        return self.browser.get(f"/admin/jobs/{job_id}").json("job-json")

    def wait_job(self, job_id: int, *, timeout: float = 3600.0, poll: float = 0.5,
                 on_progress: Callable[[float], None] | None = None) -> dict[str, Any]:
        """Poll the job's page until the job has finished; its data. A job that did not succeed
        is an error naming its status and reason. `on_progress` hears the job's progress."""
        deadline = time.monotonic() + timeout
        while True:
            data = self.job(job_id)
            if on_progress is not None:
                on_progress(float(data["progress"]))
            if data["status"] in ("succeeded", "failed", "cancelled"):
                break
            if time.monotonic() > deadline:
                raise PilotHTTPError(f"job {job_id} still {data['status']} after {timeout:g} s")
            time.sleep(poll)
        if data["status"] != "succeeded":
            raise PilotHTTPError(f"job {job_id} ({data['kind']}) {data['status']}: {data.get('error') or ''}".strip())
        return data

    def approve_model(self, slug: str, number: int) -> None:
        page = self.loop_page(slug)
        self.browser.submit(page, page.form(f"/studies/{slug}/models/{number}/approve"))

    def publish(self, slug: str, job_id: int, *, switch_phase: bool) -> None:
        """Publish a generation job's picks as the test phase."""
        page = self.loop_page(slug)
        fields = {"job": str(job_id)} | ({"switch_phase": "yes"} if switch_phase else {})
        self.browser.submit(page, page.form(f"/studies/{slug}/publish"), fields)

    def results(self, slug: str) -> dict[str, Any]:
        """The results page's data (what results.json holds)."""
        return self.browser.get(f"/admin/studies/{slug}/results").json("results-json")
