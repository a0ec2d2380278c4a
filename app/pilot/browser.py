"""A minimal form-filling browser over HTTP, for simulated participants.

A pilot must exercise the server exactly as people will: through the pages' own forms, with the
hidden fields (CSRF tokens, the plan key) the server put there, its cookies and its redirects.
So a simulated participant does not know the routes; it reads each page's forms and submits them
as a browser would, naming only the fields a person would fill in. If the participant pages
change their forms, the pilot follows without a change here.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from html.parser import HTMLParser
from typing import Any
from urllib.parse import urljoin

import httpx2

__all__ = ["Form", "FormBrowser", "Page", "PilotHTTPError"]


class PilotHTTPError(RuntimeError):
    """The server answered a simulated participant with an error page (`status`: its HTTP
    status, None when no response was at fault)."""

    def __init__(self, message: str, status: int | None = None) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class Form:
    """One `<form>`: where it goes and the fields a submit would send by default."""

    action: str
    method: str
    hidden: dict[str, str] = field(default_factory=dict)
    choices: dict[str, list[str]] = field(default_factory=dict)   # radio name -> values, in page order
    buttons: list[tuple[str, str]] = field(default_factory=list)  # (name, value) of named submit buttons


@dataclass
class Page:
    url: str
    status: int
    text: str
    forms: list[Form]
    scripts: dict[str, str]   # id -> text of <script type="application/json" id=...>

    @property
    def path(self) -> str:
        return httpx2.URL(self.url).path

    def form(self, action_suffix: str) -> Form:
        """The form whose action ends with `action_suffix` (a page has one of each kind)."""
        found = [f for f in self.forms if f.action.rstrip("/").endswith(action_suffix)]
        if not found:
            raise PilotHTTPError(f"{self.url}: no form posting to ...{action_suffix} "
                                 f"(forms: {', '.join(f.action for f in self.forms) or 'none'})")
        return found[0]

    def json(self, script_id: str) -> Any:
        if script_id not in self.scripts:
            raise PilotHTTPError(f"{self.url}: no <script id={script_id!r}> data on the page")
        return json.loads(self.scripts[script_id])


class _FormParser(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.forms: list[Form] = []
        self.scripts: dict[str, str] = {}
        self._form: Form | None = None
        self._script: str | None = None
        self._script_text: list[str] = []

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "form":
            self._form = Form(a.get("action", ""), a.get("method", "get").lower())
            self.forms.append(self._form)
        elif tag == "script" and a.get("type") == "application/json" and a.get("id"):
            self._script, self._script_text = a["id"], []
        elif self._form is not None and tag in ("input", "button") and a.get("name"):
            kind = a.get("type", "submit" if tag == "button" else "text").lower()
            if kind == "hidden":
                self._form.hidden[a["name"]] = a.get("value", "")
            elif kind == "radio":
                self._form.choices.setdefault(a["name"], []).append(a.get("value", "on"))
            elif kind == "submit":
                self._form.buttons.append((a["name"], a.get("value", "")))

    def handle_endtag(self, tag: str) -> None:
        if tag == "form":
            self._form = None
        elif tag == "script" and self._script is not None:
            self.scripts[self._script] = "".join(self._script_text)
            self._script = None

    def handle_data(self, data: str) -> None:
        if self._script is not None:
            self._script_text.append(data)


class FormBrowser:
    """Cookies, redirects and forms over one `httpx2.Client`; one instance per participant."""

    def __init__(self, client: httpx2.Client) -> None:
        """`client` follows redirects and keeps cookies (an in-process test client will do)."""
        self.client = client

    @classmethod
    def connect(cls, base_url: str, *, timeout: float = 60.0) -> FormBrowser:
        return cls(httpx2.Client(base_url=base_url, follow_redirects=True, timeout=timeout,
                                headers={"User-Agent": "explicable-pilot"}))

    def close(self) -> None:
        self.client.close()

    def __enter__(self) -> FormBrowser:
        return self

    def __exit__(self, *_: object) -> None:
        self.close()

    def get(self, url: str, params: Mapping[str, str] | None = None) -> Page:
        return self._page(self.client.get(url, params=params, follow_redirects=True))

    def submit(self, page: Page, form: Form, fields: Mapping[str, str] | None = None,
               button: tuple[str, str] | None = None,
               files: Mapping[str, tuple[str, bytes, str]] | None = None) -> Page:
        """Send `form` with its hidden fields, `fields`, the pressed `button` (name, value) and any
        `files` (field -> (file name, bytes, media type)), by the form's own method."""
        data = dict(form.hidden) | dict(fields or {})
        if button is not None:
            data[button[0]] = button[1]
        url = urljoin(page.url, form.action or page.url)
        if form.method == "get":
            return self._page(self.client.get(url, params=data, follow_redirects=True))
        return self._page(self.client.post(url, data=data, files=dict(files) if files else None,
                                           follow_redirects=True))

    def download(self, url: str, params: Mapping[str, str] | None = None) -> bytes:
        """The body of a file the page links to (an export, a PDDL file)."""
        response = self.client.get(url, params=params, follow_redirects=True)
        self._check(response)
        return response.content

    def post_json(self, page: Page, url: str, data: Mapping[str, str]) -> Any:
        """A background post as the page's script makes it (the `shown` and autosave calls)."""
        response = self.client.post(urljoin(page.url, url), data=dict(data), headers={"Accept": "application/json"})
        self._check(response)
        return response.json()

    def _page(self, response: httpx2.Response) -> Page:
        self._check(response)
        parser = _FormParser()
        parser.feed(response.text)
        return Page(str(response.url), response.status_code, response.text, parser.forms, parser.scripts)

    @staticmethod
    def _check(response: httpx2.Response) -> None:
        if response.status_code >= 400:
            raise PilotHTTPError(f"{response.request.method} {response.request.url.path} answered "
                                 f"{response.status_code}: {' '.join(response.text[:300].split())}",
                                 status=response.status_code)
