"""Request bodies and answers at the API's edge."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

RequestId = Field(min_length=8, max_length=64, pattern=r"^[A-Za-z0-9_-]+$")


class Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class StartBody(Body):
    params: dict[str, str] = Field(default_factory=dict)


class ConsentBody(Body):
    request_id: str = RequestId
    agree: bool


class AckBody(Body):
    request_id: str = RequestId


class AnswerBody(Body):
    request_id: str = RequestId
    question: str
    answer: str


class ChoiceBody(Body):
    request_id: str = RequestId
    trial: int = Field(ge=0)
    choice: Literal["yield", "pass"]
    reaction_ms: float = Field(ge=0, le=3_600_000)


class State(BaseModel):
    """Where a participant is, and what the page needs to show it."""

    token: str
    study: str
    title: str
    status: str
    step: dict[str, Any]
    score: float
    trials: int
    content: dict[str, Any] = Field(default_factory=dict)
