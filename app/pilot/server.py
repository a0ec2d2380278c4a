"""A throwaway Explicable server on a free loopback port, with a fresh database of its own.

A pilot must not touch a lab's real database, yet must exercise the real server: so it runs
`explicable db upgrade` and `explicable serve` as subprocesses against a new SQLite file in the
pilot's folder, exactly as `make run` does, and stops the server when the pilot ends. The browser
tests start their servers the same way.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import httpx2

__all__ = ["LocalServer", "cli", "free_port", "local_server"]

BIN = Path(sys.executable).parent


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class LocalServer:
    url: str
    database_url: str
    env: dict[str, str]
    log: Path


def cli(env: dict[str, str], *args: str, stdin: str | None = None, cwd: Path | None = None,
        timeout: float = 600) -> str:
    """Run `explicable ARGS` with `env`; its standard output, or RuntimeError with its stderr."""
    result = subprocess.run([str(BIN / "explicable"), *args], env=env, cwd=cwd, input=stdin,
                            capture_output=True, text=True, timeout=timeout)
    if result.returncode != 0:
        raise RuntimeError(f"explicable {' '.join(args)} failed ({result.returncode}): {result.stderr.strip()}")
    return result.stdout


@contextmanager
def local_server(folder: Path, *, studies: Sequence[Path] = (), env: dict[str, str] | None = None,
                 cwd: Path | None = None, start_timeout: float = 60.0) -> Iterator[LocalServer]:
    """Migrate a new SQLite file in `folder`, import `studies`, serve until the block ends."""
    folder.mkdir(parents=True, exist_ok=True)
    database_url = f"sqlite:///{folder / 'explicable.db'}"
    # Every simulated participant and test browser comes from 127.0.0.1: the per-address limit
    # of new participants is off, as in a lab behind one address.
    env = {**os.environ, "DATABASE_URL": database_url, "ENVIRONMENT": "test",
           "SECRET_KEY": "local-server-" + os.urandom(16).hex(), "NEW_PARTICIPANTS_PER_ADDRESS": "0",
           **(env or {})}
    cli(env, "db", "upgrade", cwd=cwd)
    if studies:
        cli(env, "study", "import", *(str(s) for s in studies), cwd=cwd)
    port = free_port()
    log_path = folder / "server.log"
    with open(log_path, "w") as log:
        server = subprocess.Popen([str(BIN / "explicable"), "serve", "--host", "127.0.0.1", "--port", str(port)],
                                  env=env, cwd=cwd, stdout=log, stderr=subprocess.STDOUT)
        url = f"http://127.0.0.1:{port}"
        try:
            deadline = time.monotonic() + start_timeout
            while True:
                try:
                    if httpx2.get(f"{url}/healthz", timeout=1).status_code == 200:
                        break
                except httpx2.HTTPError:
                    pass
                if server.poll() is not None or time.monotonic() > deadline:
                    raise RuntimeError(f"the server did not start: {log_path.read_text()}")
                time.sleep(0.1)
            yield LocalServer(url, database_url, env, log_path)
        finally:
            server.terminate()
            try:
                server.wait(timeout=10)
            except subprocess.TimeoutExpired:
                server.kill()
                server.wait()
