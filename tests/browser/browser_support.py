"""Browser-test helpers: a real uvicorn server on a free loopback port with a temporary database
holding the shipped car and delivery studies, and Debian's Chromium driven by Playwright (each
browser with a fresh user-data-dir, as DEVELOPERS.md asks; Playwright cannot download one here).

The fixtures built on these live in conftest.py.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from app.pilot.server import LocalServer, cli, local_server

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "tests" / "artifacts"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
# axe-core from the npm registry, installed by `make axe` (part of `make test`) under .venv/npm.
AXE_JS = REPO / ".venv" / "npm" / "node_modules" / "axe-core" / "axe.min.js"
AXE_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]


SECRET = "browser-tests-" + "s" * 40
# An imported database per set of studies, made once a session and copied for each server:
# importing the two shipped studies is a command of about two seconds.
_IMPORTED: dict[tuple[Path, ...], Path] = {}


def _imported(studies: tuple[Path, ...]) -> Path:
    if studies not in _IMPORTED:
        folder = Path(tempfile.mkdtemp(prefix="imported-"))
        env = {**os.environ, "DATABASE_URL": f"sqlite:///{folder / 'explicable.db'}", "ENVIRONMENT": "test",
               "SECRET_KEY": SECRET}
        cli(env, "db", "upgrade", cwd=REPO)
        if studies:
            cli(env, "study", "import", *(str(s) for s in studies), cwd=REPO)
        _IMPORTED[studies] = folder / "explicable.db"
    return _IMPORTED[studies]


@contextmanager
def live_server(folder: Path, studies: tuple[str, ...] = ("studies/car", "studies/delivery")) -> Iterator[LocalServer]:
    """A real server on a fresh SQLite file holding `studies` (those present), until the block ends."""
    present = tuple(Path(s) if Path(s).is_absolute() else REPO / s for s in studies)
    present = tuple(s for s in present if (s / "study.toml").is_file())
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(_imported(present), folder / "explicable.db")
    with local_server(folder, cwd=REPO, env={"SECRET_KEY": SECRET}) as live:
        yield live


@contextmanager
def open_browser(driver: object, **context_options: object) -> Iterator[object]:
    """A fresh Chromium (its own temporary user-data-dir), closed and removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="chromium-") as profile:
        context = driver.chromium.launch_persistent_context(  # type: ignore[attr-defined]
            profile, executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1366, "height": 900}, **context_options)
        try:
            yield context
        finally:
            context.close()


def audit(page: object, what: str) -> None:
    """Fail with every WCAG 2 A/AA violation axe-core finds on the page as it is now.

    The script is evaluated through the DevTools protocol, which the site's Content-Security-Policy
    does not govern, so the audit needs no exception in the policy.
    """
    if not AXE_JS.is_file():
        raise AssertionError(f"{AXE_JS} is missing: run `make axe` (part of `make test`)")
    page.evaluate(AXE_JS.read_text(encoding="utf-8"))  # type: ignore[attr-defined]
    violations = page.evaluate(  # type: ignore[attr-defined]
        """async (tags) => (await axe.run(document, {runOnly: {type: "tag", values: tags}})).violations
               .map(v => `${v.id} (${v.impact}): ${v.help}; at ${v.nodes.map(n => n.target.join(" ")).join(", ")}`)""",
        AXE_TAGS)
    assert not violations, f"axe-core WCAG 2 A/AA violations on {what} ({page.url}):\n" + "\n".join(violations)  # type: ignore[attr-defined]
