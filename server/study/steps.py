"""A participant's journey as data: a model per step, the moves between them, and the
status each step implies.

One discriminated union (on ``kind``) types the participant row's ``step`` column, the
``step`` of the state the API sends (and so the OpenAPI), the page's step modules and the
bots, which take whatever step the server gives (the way oTree's bots follow its
``page_sequence``). An online participant goes

    check? -> consent -> instructions -> question* -> trial (clip, outcome)* -> survey? -> done

and an in-person one drives instead of watching trials: ``practice*`` then ``drive*``.
``done`` carries the outcome that ended the journey, which is its status.
"""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    TypeAdapter,
    model_serializer,
)

# Statuses in the order a participant passes them; the done step's outcomes end it.
ACTIVE_STATUSES = ("started", "consented", "in-progress")
OUTCOMES = ("completed", "withdrawn", "screened-out", "full", "unsupported")
Outcome = Literal["completed", "withdrawn", "screened-out", "full", "unsupported"]


class BaseStep(BaseModel):
    """One step; ``status`` is what a participant there is (``timed-out`` overlays it)."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    kind: str
    status_here: ClassVar[str] = "in-progress"

    @property
    def status(self) -> str:
        return self.status_here

    @model_serializer(mode="wrap")
    def _without_unset_details(self, handler: SerializerFunctionWrapHandler):  # type: ignore[no-untyped-def]
        # A detail a step does not have this time (a question's feedback before a wrong
        # answer) is left out rather than sent as null: the page tests for its presence.
        # (No return annotation: with one, pydantic would give the OpenAPI that type's
        # schema instead of the model's.)
        data = handler(self)
        return {k: v for k, v in data.items() if v is not None}


class CheckStep(BaseStep):
    """The browser check before consent (only when the study sets requirements)."""

    kind: Literal["check"] = "check"
    status_here: ClassVar[str] = "started"


class ConsentStep(BaseStep):
    kind: Literal["consent"] = "consent"
    status_here: ClassVar[str] = "started"


class InstructionsStep(BaseStep):
    kind: Literal["instructions"] = "instructions"
    status_here: ClassVar[str] = "consented"


class QuestionStep(BaseStep):
    """Qualifying question ``index``; after a wrong answer with attempts left, its feedback."""

    kind: Literal["question"] = "question"
    status_here: ClassVar[str] = "consented"
    index: int = Field(ge=0)
    feedback: str | None = None
    attempts_left: int | None = Field(default=None, ge=1)


class PracticeStep(BaseStep):
    """In person: practice drive ``run`` (0-based), before the trials."""

    kind: Literal["practice"] = "practice"
    run: int = Field(ge=0)


class DriveStep(BaseStep):
    """In person: live trial ``index``, driven."""

    kind: Literal["drive"] = "drive"
    index: int = Field(ge=0)


class TrialStep(BaseStep):
    """Online trial ``index``: its clip (then the choice), or the outcome of the choice."""

    kind: Literal["trial"] = "trial"
    index: int = Field(ge=0)
    phase: Literal["clip", "outcome"]


class SurveyStep(BaseStep):
    kind: Literal["survey"] = "survey"


class DoneStep(BaseStep):
    """The end, and why: the outcome is the participant's status. A browser that cannot
    take part (``unsupported``) is told which requirements it missed and what to change."""

    kind: Literal["done"] = "done"
    outcome: Outcome
    unmet: list[str] | None = None
    shortfalls: list[str] | None = None

    @property
    def status(self) -> str:
        return self.outcome


Step = Annotated[
    CheckStep
    | ConsentStep
    | InstructionsStep
    | QuestionStep
    | PracticeStep
    | DriveStep
    | TrialStep
    | SurveyStep
    | DoneStep,
    Field(discriminator="kind"),
]
STEP = TypeAdapter(Step)
KINDS: tuple[str, ...] = tuple(
    m.model_fields["kind"].default
    for m in (
        CheckStep,
        ConsentStep,
        InstructionsStep,
        QuestionStep,
        PracticeStep,
        DriveStep,
        TrialStep,
        SurveyStep,
        DoneStep,
    )
)
_FIRST_TRIALS = ("trial", "practice", "drive", "done")  # "done": every condition was full
# Which kinds may follow each: the journey's shape, checked on every move.
TRANSITIONS: dict[str, tuple[str, ...]] = {
    "check": ("consent", "done"),
    "consent": ("instructions", "done"),
    "instructions": ("question", *_FIRST_TRIALS),
    "question": ("question", *_FIRST_TRIALS),
    "practice": ("practice", "drive"),
    "drive": ("drive", "survey", "done"),
    "trial": ("trial", "survey", "done"),
    "survey": ("done",),
    "done": (),
}


def parse(data: Any) -> BaseStep:
    """A step from its stored or sent form (a dict), checked."""
    return STEP.validate_python(data)


def may_follow(before: BaseStep, after: BaseStep) -> bool:
    """Whether ``after`` may come next after ``before`` (a trial's clip before its outcome,
    and each index after the one before, are the store's to check)."""
    return after.kind in TRANSITIONS[before.kind]


def first(requirements: bool) -> BaseStep:
    """Where a new participant starts: the browser check if the study sets requirements."""
    return CheckStep() if requirements else ConsentStep()
