"""Browser-test helpers: a real uvicorn server on a free loopback port with a temporary database
holding the shipped car and delivery studies, and Debian's Chromium driven by Playwright (each
browser with a fresh user-data-dir, as DEVELOPERS.md asks; Playwright cannot download one here).

The fixtures built on these live in conftest.py.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[2]
ARTIFACTS = REPO / "tests" / "artifacts"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
BIN = Path(sys.executable).parent
# axe-core from the npm registry, installed by `make axe` (part of `make test`) under .venv/npm.
AXE_JS = REPO / ".venv" / "npm" / "node_modules" / "axe-core" / "axe.min.js"
AXE_TAGS = ["wcag2a", "wcag2aa", "wcag21a", "wcag21aa"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class LiveServer:
    url: str
    database_url: str
    env: dict[str, str]


def _cli(env: dict[str, str], *args: str) -> None:
    result = subprocess.run([str(BIN / "explicable"), *args], env=env, cwd=REPO, capture_output=True, text=True,
                            timeout=600)
    assert result.returncode == 0, f"explicable {' '.join(args)} failed: {result.stderr}"


@contextmanager
def live_server(folder: Path, studies: tuple[str, ...] = ("studies/car", "studies/delivery")) -> Iterator[LiveServer]:
    """Migrate a fresh SQLite file, import `studies`, and serve it with uvicorn until the block ends."""
    database_url = f"sqlite:///{folder / 'explicable.db'}"
    env = {**os.environ, "DATABASE_URL": database_url, "ENVIRONMENT": "test",
           "SECRET_KEY": "browser-tests-" + "s" * 40}
    _cli(env, "db", "upgrade")
    present = tuple(s for s in studies if (REPO / s / "study.toml").is_file())
    if present:
        _cli(env, "study", "import", *present)
    port = free_port()
    log = open(folder / "uvicorn.log", "w")
    server = subprocess.Popen([str(BIN / "explicable"), "serve", "--host", "127.0.0.1", "--port", str(port)],
                              env=env, cwd=REPO, stdout=log, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 30
        while True:
            try:
                if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            if server.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"server did not start: {(folder / 'uvicorn.log').read_text()}")
            time.sleep(0.1)
        yield LiveServer(url, database_url, env)
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        log.close()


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
