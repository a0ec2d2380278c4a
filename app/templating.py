"""Jinja2 rendering: a whole page, or one block of the same template for an htmx request.

One template per page and no duplicated markup: a route renders `plan.html`, and an htmx request
for a label's status renders only that template's `label_status` block (the jinja2-fragments
idea, in a few lines).
"""

from __future__ import annotations

import hashlib
import re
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
    """Plain study text (description, consent, instructions) as HTML, the way a researcher wrote
    it in study.toml: a blank line separates paragraphs; a single newline is only where the TOML
    line wrapped, so it joins the lines (as in Markdown); lines starting with "- " or "* " are list
    items (an indented line continues the item above). Everything is escaped: the text never
    becomes markup."""
    html: list[str] = []
    for block in re.split(r"\n[ \t]*\n", (text or "").strip()):
        runs: list[tuple[bool, list[str]]] = []   # (is a list, its items or its lines)
        for raw in block.splitlines():
            line = raw.strip()
            if not line:
                continue
            if line.startswith(("- ", "* ")):
                if not runs or not runs[-1][0]:
                    runs.append((True, []))
                runs[-1][1].append(line[2:].strip())
            elif runs and runs[-1][0] and raw[:1].isspace():
                runs[-1][1][-1] += " " + line
            elif runs and not runs[-1][0]:
                runs[-1][1].append(line)
            else:
                runs.append((False, [line]))
        for is_list, parts in runs:
            if is_list:
                html.append("<ul>" + "".join(f"<li>{escape(item)}</li>" for item in parts) + "</ul>")
            else:
                html.append(f"<p>{escape(' '.join(parts))}</p>")
    return Markup("\n".join(html))


@lru_cache(maxsize=256)
def _file_hash(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:10]


@lru_cache(maxsize=512)
def file_version(name: str) -> str:
    """The content hash of static file `name` ("missing" if there is none); computed once per
    process (a deploy restarts the server)."""
    path = project_root() / "static" / name
    return _file_hash(str(path)) if path.is_file() else "missing"


def static_url(name: str) -> str:
    """`/static/<name>?v=<content hash>`: browsers cache assets forever and still see updates."""
    return f"/static/{name}?v={file_version(name)}"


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
