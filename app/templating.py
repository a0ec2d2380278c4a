"""Jinja2 rendering: a whole page, or one block of the same template for an htmx request.

One template per page and no duplicated markup: a route renders `plan.html`, and an htmx request
for a label's status renders only that template's `label_status` block (the jinja2-fragments
idea, in a few lines).
"""

from __future__ import annotations

import hashlib
from functools import lru_cache
from pathlib import Path
from typing import Any

from fastapi import Request
from fastapi.responses import HTMLResponse
from jinja2 import Environment, FileSystemLoader, select_autoescape
from markupsafe import Markup, escape

from app.config import project_root


@lru_cache(maxsize=1)
def environment() -> Environment:
    env = Environment(
        loader=FileSystemLoader(str(project_root() / "templates")),
        autoescape=select_autoescape(["html"]),
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.globals["static"] = static_url
    env.filters["paragraphs"] = paragraphs
    return env


def paragraphs(text: str | None) -> Markup:
    """Plain study text (consent, instructions) as HTML paragraphs; single newlines become
    line breaks, and lines starting with "- " become a list."""
    blocks = []
    for block in (text or "").strip().split("\n\n"):
        lines = [line.rstrip() for line in block.strip().splitlines() if line.strip()]
        if not lines:
            continue
        if all(line.lstrip().startswith(("- ", "* ")) for line in lines):
            items = "".join(f"<li>{escape(line.lstrip()[2:])}</li>" for line in lines)
            blocks.append(f"<ul>{items}</ul>")
        else:
            blocks.append("<p>" + "<br>".join(str(escape(line)) for line in lines) + "</p>")
    return Markup("\n".join(blocks))


@lru_cache(maxsize=256)
def _file_hash(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:10]


def static_url(name: str) -> str:
    """`/static/<name>?v=<content hash>`: browsers cache assets forever and still see updates."""
    path = project_root() / "static" / name
    version = _file_hash(str(path)) if path.is_file() else "missing"
    return f"/static/{name}?v={version}"


def is_htmx(request: Request) -> bool:
    return request.headers.get("HX-Request") == "true"


def render(request: Request, template: str, context: dict[str, Any], *, status_code: int = 200,
           block: str | None = None) -> HTMLResponse:
    """Render `template` (or only its `block`) with `request` in the context."""
    tmpl = environment().get_template(template)
    values = {"request": request, **context}
    if block is None:
        html = tmpl.render(values)
    else:
        html = "".join(tmpl.blocks[block](tmpl.new_context(values)))
    return HTMLResponse(html, status_code=status_code)
