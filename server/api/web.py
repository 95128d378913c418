"""The ``study_web/`` directory and the pages the server fills from it (in a study's words)."""

from __future__ import annotations

import html
from pathlib import Path
from string import Template
from typing import Any

from fastapi.responses import HTMLResponse

from server.study.texts import Texts

WEB = Path(__file__).resolve().parents[2] / "study_web"


def _fill(page: str, texts: Texts, **values: str) -> str:
    """A page of ``study_web`` with its ``$name`` places filled: the texts, escaped."""
    words = {k: html.escape(str(v)) for k, v in texts.model_dump().items() if isinstance(v, str)}
    return Template((WEB / page).read_text()).substitute(words | values)


def page_for(
    message: str, reason: str, exit: dict[str, Any] | None, status: int, texts: Texts
) -> HTMLResponse:
    """A page a person can read for a study link that starts nobody: why, what to do, and
    the study's exit (a code to paste, a link back to the recruiter) where there is one."""
    esc = html.escape
    parts = []
    if exit and exit.get("code"):
        parts.append(
            f'<p>{esc(texts.your_code)}</p><p><span class="code" id="exit-code">'
            f"{esc(exit['code'])}</span></p>"
        )
    if exit and exit.get("redirect_url"):
        url = esc(exit["redirect_url"], quote=True)
        parts.append(f'<p><a id="exit-link" href="{url}">{esc(texts.back_to_recruiter)}</a></p>')
    heading = UNKNOWN_HEADING if reason == "unknown" else getattr(texts, f"{reason}_heading")
    body = _fill(
        "unavailable.html", texts,
        heading=esc(heading), message=esc(message), reason=reason, exit="".join(parts),
    )  # fmt: skip
    return HTMLResponse(body, status_code=status)


# An unknown study has no texts of its own: this one is English.
UNKNOWN_HEADING = "There is no study at this address"


def start_page(texts: Texts) -> HTMLResponse:
    """The study link's page, in the study's words (its script starts with a POST)."""
    return HTMLResponse(_fill("start.html", texts))
