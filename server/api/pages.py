"""The browser front end: HTML pages and the static files under ``study_web/``."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.responses import FileResponse

from server.api.web import WEB

router = APIRouter(include_in_schema=False)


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
