"""The browser front end: HTML pages and the static files under ``study_web/``."""

from __future__ import annotations

import html
from pathlib import Path
from string import Template
from typing import Any

from fastapi import APIRouter
from fastapi.responses import FileResponse, HTMLResponse

WEB = Path(__file__).resolve().parents[2] / "study_web"

router = APIRouter(include_in_schema=False)

HEADINGS = {
    "paused": "This study is paused",
    "closed": "This study has closed",
    "full": "This study is full",
    "unknown": "There is no study at this address",
}


def page_for(message: str, reason: str, exit: dict[str, Any] | None, status: int) -> HTMLResponse:
    """A page a person can read for a study link that starts nobody: why, what to do, and
    the study's exit (a code to paste, a link back to the recruiter) where there is one."""
    esc = html.escape
    parts = []
    if exit and exit.get("code"):
        parts.append(
            f'<p>Your code:</p><p><span class="code" id="exit-code">{esc(exit["code"])}</span></p>'
        )
    if exit and exit.get("redirect_url"):
        url = esc(exit["redirect_url"], quote=True)
        parts.append(f'<p><a id="exit-link" href="{url}">Go back to the recruiter</a></p>')
    template = Template((WEB / "unavailable.html").read_text())
    body = template.substitute(
        heading=esc(HEADINGS[reason]), message=esc(message), reason=reason, exit="".join(parts)
    )
    return HTMLResponse(body, status_code=status)


@router.get("/")
def home() -> FileResponse:
    return FileResponse(WEB / "index.html")


@router.get("/p/{token}")
def participant_page(token: str) -> FileResponse:
    # The page reads its token from its own address and asks the API for the step.
    return FileResponse(WEB / "participant.html")


@router.get("/admin")
def experimenter_page() -> FileResponse:
    return FileResponse(WEB / "admin.html")
