"""Request bodies and answers at the API's edge."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

from server.study.steps import Step

RequestId = Field(min_length=8, max_length=64, pattern=r"^[A-Za-z0-9_-]+$")
# A study link's parameters: recruiters' ids are tens of characters (a Prolific id 24,
# an MTurk assignment id 30), and an anonymous arrival must not store more than that.
LinkParams = Annotated[
    dict[
        Annotated[str, StringConstraints(max_length=64)],
        Annotated[str, StringConstraints(max_length=100)],
    ],
    Field(max_length=20),
]


class Body(BaseModel):
    model_config = ConfigDict(extra="forbid")


class StartBody(Body):
    params: LinkParams = Field(default_factory=dict)


class ConsentBody(Body):
    request_id: str = RequestId
    agree: bool


class AckBody(Body):
    request_id: str = RequestId


class AnswerBody(Body):
    request_id: str = RequestId
    question: str = Field(max_length=100)
    answer: str = Field(max_length=500)


class TrialQuality(Body):
    """How the clip was seen, as the page measured it (see the long export's codebook)."""

    frame_median_ms: float = Field(ge=0, le=60_000)
    frame_p95_ms: float = Field(ge=0, le=60_000)
    frame_max_ms: float = Field(ge=0, le=60_000)
    dropped_frames: int = Field(ge=0, le=1_000_000)
    hidden_ms: float = Field(ge=0, le=86_400_000)
    blur_events: int = Field(ge=0, le=100_000)
    replays: int = Field(ge=0, le=100_000)
    viewport_w: int = Field(ge=0, le=100_000)
    viewport_h: int = Field(ge=0, le=100_000)
    device_pixel_ratio: float = Field(gt=0, le=20)


class ChoiceBody(Body):
    request_id: str = RequestId
    trial: int = Field(ge=0)
    choice: Literal["yield", "pass"]
    reaction_ms: float = Field(ge=0, le=3_600_000)
    quality: TrialQuality | None = None  # None: a bot, or a page that measured nothing


class SurveyBody(Body):
    request_id: str = RequestId
    answers: dict[
        Annotated[str, StringConstraints(max_length=100)],
        Annotated[str, StringConstraints(max_length=2000)] | float | None,
    ] = Field(max_length=100)


class CheckBody(Body):
    """What the page measured of the participant's browser before consent."""

    request_id: str = RequestId
    width: int = Field(ge=0, le=100_000)
    height: int = Field(ge=0, le=100_000)
    pointer: Literal["fine", "coarse", "none"]
    keyboard: bool
    fps: float = Field(ge=0, le=1_000)


class State(BaseModel):
    """Where a participant is, and what the page needs to show it."""

    token: str
    study: str
    title: str
    status: str
    step: Step  # a model per kind (``study/steps.py``): the journey's steps
    score: float
    trials: int
    content: dict[str, Any] = Field(default_factory=dict)
    texts: dict[str, Any] = Field(default_factory=dict)  # the study's participant-facing words


Frame = list[list[float]]  # per agent (robot, human): x, y, heading


class Scene(BaseModel):
    """A setting's description (``Scenario.to_dict``) and one typical start, to draw."""

    scenario: dict[str, Any]
    still: Frame


class Answered(BaseModel):
    correct: bool
    state: State


class Clip(BaseModel):
    """The start of the current trial's interaction, to play before the choice."""

    trial: int
    of: int
    setting: str
    interaction: int
    scenario: dict[str, Any]
    dt: float
    frames: list[Frame]
    choices: dict[str, str]
    score: float
    attention: str | None  # an attention check: the choice it asks for, stated on screen


class TrialOutcome(BaseModel):
    """What the choice led to: the rest of the interaction, the points and the score."""

    trial: int
    setting: str
    choice: str
    frames: list[Frame]
    points: float
    running_score: float
    outcome: dict[str, Any]
    attention: bool
    attention_correct: bool | None


class FieldProblem(BaseModel):
    field: str
    message: str


class InvalidRequest(BaseModel):
    """What a 422 answers: the problems, joined; by field when the request's shape was
    wrong (``app._invalid``), none when it broke a rule of the study's (a name taken)."""

    detail: str
    errors: list[FieldProblem] = []
