"""The server benchmark's baseline route, mounted only when INFLUENCE_BENCH=1."""

from __future__ import annotations

from fastapi import APIRouter, Request
from sqlalchemy import select

from server.api.deps import writing
from server.store.models import Event, Study

router = APIRouter()


@router.post("/bench/insert", include_in_schema=False)
def bench_insert(body: dict[str, str], request: Request) -> dict[str, str]:
    """The least a request can do that writes a row: one event, committed before the answer."""
    with writing(request) as session:
        study_id = session.scalar(select(Study.id).where(Study.name == body["study"]))
        session.add(Event(study_id=study_id, kind="bench", data={}, request_id=body["request_id"]))
    return {"ok": body["request_id"]}
