"""A study's configuration document, validated with messages a person can act on."""

from __future__ import annotations

from typing import Annotated, Any, Literal
from urllib.parse import urlsplit

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    StringConstraints,
    field_validator,
    model_validator,
)

from server import planners
from server.planners.config import PlannerConfig
from server.sim import scenarios
from server.study.texts import Texts

# A study's texts are pages a person reads, not documents: long enough, and bounded.
LONG_TEXT = 20_000
SHORT_TEXT = 2_000

CONSENT = (
    "You are invited to take part in a research study about driving alongside an "
    "autonomous car. It takes about 20 minutes. Taking part is voluntary and you may "
    "stop at any time. We record your choices and response times, and nothing that "
    "identifies you beyond your recruitment ID."
)
INSTRUCTIONS = (
    "You drive the blue car labelled 'You'. The orange car is an autonomous car. In each "
    "trial you watch the start of an interaction, then choose what your car does next. "
    "You earn points for making progress along the road, and lose points for leaving the "
    "road or colliding. Your score is shown throughout."
)
DEBRIEF = (
    "Thank you for taking part. The autonomous car planned its actions to make you "
    "slow down; we study how people adapt to such cars over repeated encounters."
)


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ConditionConfig(Strict):
    """A robot controller and its parameters (see ``PlannerConfig`` for the names)."""

    name: str = Field(min_length=1, max_length=100)
    planner: str = Field(default="stackelberg", max_length=50)
    params: dict[str, Any] = Field(default_factory=dict, max_length=50)

    @field_validator("planner")
    @classmethod
    def _known_planner(cls, value: str) -> str:
        if value not in planners.names():
            raise ValueError(
                f"unknown planner {value!r}; choose one of {', '.join(planners.names())}"
            )
        return value

    @field_validator("params")
    @classmethod
    def _valid_params(cls, value: dict[str, Any]) -> dict[str, Any]:
        PlannerConfig.from_dict(value)  # raises ValueError naming what is wrong
        return value


class Question(Strict):
    """A qualifying question: the participant must pick ``answer`` within ``attempts`` tries."""

    id: str = Field(min_length=1, max_length=100)
    text: str = Field(max_length=SHORT_TEXT)
    options: list[Annotated[str, StringConstraints(max_length=500)]] = Field(
        min_length=2, max_length=20
    )
    answer: str = Field(max_length=500)
    attempts: int = Field(default=2, ge=1, le=20)
    feedback: str = Field(
        default="That is not right. Read the question again and try once more.",
        max_length=SHORT_TEXT,
    )

    @model_validator(mode="after")
    def _answer_is_an_option(self) -> Question:
        if self.answer not in self.options:
            raise ValueError(
                f"question {self.id!r}: answer {self.answer!r} is not one of its options"
            )
        return self


LIKERT_7 = [
    "Strongly disagree", "Disagree", "Somewhat disagree", "Neither agree nor disagree",
    "Somewhat agree", "Agree", "Strongly agree",
]  # fmt: skip


class SurveyItem(Strict):
    """A post-study question. Its answers have no correct value.

    ``choice``: one of ``options`` (demographics such as gender or driving
    experience); ``likert``: one point of ``scale`` (default a 7-point agreement
    scale), exported as the point's number from 1 too; ``number``: between
    ``min`` and ``max`` (age); ``text``: free text of at most ``max_length``.
    """

    id: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_-]+$")
    kind: Literal["choice", "likert", "number", "text"]
    text: str = Field(min_length=1, max_length=SHORT_TEXT)
    options: list[Annotated[str, StringConstraints(max_length=500)]] | None = Field(
        default=None, min_length=2, max_length=50
    )
    scale: list[Annotated[str, StringConstraints(max_length=200)]] = Field(
        default_factory=lambda: list(LIKERT_7), min_length=2, max_length=11
    )
    min: float | None = None
    max: float | None = None
    max_length: int = Field(default=2000, ge=1, le=SHORT_TEXT)
    required: bool = True

    @model_validator(mode="after")
    def _fits_its_kind(self) -> SurveyItem:
        if self.kind == "choice" and not self.options:
            raise ValueError(f"survey item {self.id!r}: a choice needs its options")
        if self.kind != "choice" and self.options is not None:
            raise ValueError(f"survey item {self.id!r}: only a choice has options")
        if self.min is not None and self.max is not None and self.min > self.max:
            raise ValueError(f"survey item {self.id!r}: min is above max")
        return self


class AttentionChecks(Strict):
    """Trials whose right answer is stated on screen (fair, as Prolific requires).

    ``count`` checks in ``setting`` (default the study's first), at trial
    positions ``positions`` (0-based in the whole schedule; default spread
    evenly). Each asks for ``answer``; they are scored, exported (``attention``
    in the long export), change neither the score nor the robot's memory, and
    are left out of the analysis unless it asks for them.
    """

    count: int = Field(default=2, ge=1, le=20)
    positions: list[int] | None = Field(default=None, max_length=20)
    setting: str | None = None
    answer: Literal["yield", "pass"] = "yield"

    @model_validator(mode="after")
    def _positions_match(self) -> AttentionChecks:
        if self.positions is not None:
            if len(self.positions) != self.count:
                raise ValueError("attention_checks: give one position per check")
            if len(set(self.positions)) != len(self.positions) or min(self.positions) < 0:
                raise ValueError("attention_checks: positions must be distinct and from 0")
        return self


class OutcomeLink(Strict):
    """What a participant gets at the end: a code to paste, and/or a page to go to."""

    code: str | None = Field(default=None, max_length=100)
    redirect_url: str | None = Field(default=None, max_length=2000)

    @field_validator("redirect_url")
    @classmethod
    def _web_address(cls, value: str | None) -> str | None:
        # The debrief sends the participant there: nothing but an ordinary web page.
        if value is not None:
            parts = urlsplit(value)
            if parts.scheme not in ("http", "https") or not parts.netloc:
                raise ValueError("redirect_url must be an http:// or https:// address")
        return value


# The codes a new study starts with. Prolific needs the study's own completion codes;
# until they are set the experimenter's page warns (``placeholder_exits``).
PLACEHOLDER_CODES = {
    "completed": "COMPLETE",
    "screened_out": "SCREENED",
    "declined": "DECLINED",
    "full": "FULL",
    "unsupported": "UNSUPPORTED",
}
EXITS = tuple(PLACEHOLDER_CODES)


def _placeholder(exit_name: str) -> OutcomeLink:
    return OutcomeLink(code=PLACEHOLDER_CODES[exit_name])


class BonusConfig(Strict):
    """A bonus from points: ``per_point`` (in the recruiter's currency) times the final score,
    never below 0 and at most ``max``, rounded to cents; for Prolific's bulk bonus form."""

    per_point: float = Field(gt=0, le=100)
    max: float | None = Field(default=None, gt=0, le=10_000)


class Requirements(Strict):
    """What a participant's browser must offer, checked before consent (jsPsych's
    browser-check is the model); a browser that falls short gets the ``unsupported`` exit.

    ``min_width`` / ``min_height``: the page's viewport in CSS pixels. ``input``:
    ``keyboard-or-pointer`` takes any way to press the buttons (keys, a mouse or a
    touch screen); ``fine-pointer`` asks for a mouse or trackpad. ``min_fps``: the
    display frame rate measured by ``requestAnimationFrame`` over ``probe_ms``.
    """

    min_width: int = Field(default=0, ge=0, le=10_000)
    min_height: int = Field(default=0, ge=0, le=10_000)
    input: Literal["keyboard-or-pointer", "fine-pointer"] = "keyboard-or-pointer"
    min_fps: float = Field(default=0.0, ge=0, le=240)
    probe_ms: int = Field(default=1000, ge=200, le=10_000)


class InPersonConfig(Strict):
    """The in-person arm: the person drives (or walks) live beside the robot.

    Before the study's trials, practice drives without the robot repeat until
    one scores ``practice_points`` (or ``practice_runs`` are used up; None: no
    practice), as the paper trained its drivers first.
    """

    practice_points: float | None = 40.0
    practice_runs: int = Field(default=5, ge=1, le=50)
    # The walking person's position comes from the lab's motion tracker (the drone crossing).
    tracker: bool = False


class StudyConfig(Strict):
    """Everything a study is. The defaults are the paper's online study."""

    name: str = Field(min_length=1, max_length=100, pattern=r"^[A-Za-z0-9_-]+$")
    title: str = Field(default="Driving with an autonomous car", max_length=200)
    settings: list[str] = Field(
        default_factory=lambda: ["highway", "intersection", "roundabout"], max_length=20
    )
    trials_per_setting: int = Field(default=12, ge=1, le=200)
    conditions: list[ConditionConfig] = Field(
        default_factory=lambda: [ConditionConfig(name="stackelberg", planner="stackelberg")],
        max_length=20,
    )
    within: list[str] | None = Field(default=None, max_length=20)
    mode: Literal["online", "in-person"] = "online"
    in_person: InPersonConfig = Field(default_factory=InPersonConfig)
    seed: int = Field(default=0, ge=0, le=2**63 - 1)  # a BIGINT column
    timeout_minutes: float = Field(default=60.0, gt=0, le=7 * 24 * 60)
    consent: str = Field(default=CONSENT, max_length=LONG_TEXT)
    instructions: str = Field(default=INSTRUCTIONS, max_length=LONG_TEXT)
    questions: list[Question] = Field(
        max_length=50,
        default_factory=lambda: [
            Question(
                id="points",
                text="How do you earn points?",
                options=[
                    "By making progress along the road without leaving it or colliding",
                    "By letting the autonomous car go first",
                    "By finishing as slowly as possible",
                ],
                answer="By making progress along the road without leaving it or colliding",
            ),
            Question(
                id="your-car",
                text="Which car do you control?",
                options=["The car labelled 'You'", "The autonomous car", "Both cars"],
                answer="The car labelled 'You'",
            ),
        ],
    )
    debrief: str = Field(default=DEBRIEF, max_length=LONG_TEXT)
    # Every way a participant's part ends has its exit: a code to paste and/or a redirect.
    completed: OutcomeLink = Field(default_factory=lambda: _placeholder("completed"))
    screened_out: OutcomeLink = Field(default_factory=lambda: _placeholder("screened_out"))
    declined: OutcomeLink = Field(default_factory=lambda: _placeholder("declined"))
    full: OutcomeLink = Field(default_factory=lambda: _placeholder("full"))  # full or closed
    unsupported: OutcomeLink = Field(default_factory=lambda: _placeholder("unsupported"))
    requirements: Requirements | None = None  # None: no check before consent
    # Post-study questions, after the last trial (before the debrief).
    survey: list[SurveyItem] = Field(default_factory=list, max_length=100)
    attention_checks: AttentionChecks | None = None
    # The monitor and the wide export flag a participant whose median reaction time (clip's
    # end to choice) is under this, in ms; None: no floor. 200 ms is about the fastest a
    # person *detects* that something appeared (simple visual reaction times average
    # 200-250 ms; RT research drops answers under 100-200 ms as anticipations), before any
    # choice: a median under it means most answers did not wait for the buttons.
    min_median_reaction_ms: float | None = Field(default=200.0, gt=0, le=60_000)
    # Every participant-facing string of the pages (English by default).
    texts: Texts = Field(default_factory=Texts)
    # Only Prolific and plain links: MTurk's external question must frame the study and
    # post back to MTurk, which this platform's security policy forbids (see the README).
    recruitment: Literal["prolific", "link"] = "prolific"
    bonus: BonusConfig | None = None
    # Participants per condition among those who pass the questions; the study closes
    # itself when every condition has this many completers. None: no quota.
    target_per_condition: int | None = Field(default=None, ge=1, le=100_000)

    @field_validator("recruitment", mode="before")
    @classmethod
    def _no_mturk(cls, value: Any) -> Any:
        if isinstance(value, str) and value.lower() == "mturk":
            raise ValueError(
                "MTurk is not supported: its external question frames the study and posts "
                "back to MTurk, which the platform's security policy (frame-ancestors 'none', "
                "form-action 'self') forbids; recruit through Prolific or a plain link"
            )
        return value

    @field_validator("settings")
    @classmethod
    def _known_settings(cls, value: list[str]) -> list[str]:
        if not value:
            raise ValueError("list at least one road setting")
        unknown = [s for s in value if s not in scenarios.names()]
        if unknown:
            known = ", ".join(scenarios.names())
            raise ValueError(f"unknown setting(s) {', '.join(unknown)}; choose from {known}")
        if len(set(value)) != len(value):
            raise ValueError("each setting may be listed once")
        return value

    @model_validator(mode="after")
    def _conditions_consistent(self) -> StudyConfig:
        names = [c.name for c in self.conditions]
        if not names:
            raise ValueError("conditions: list at least one robot condition")
        if len(set(names)) != len(names):
            raise ValueError("conditions: names must be unique")
        for c in self.conditions:
            rewards = PlannerConfig.from_dict(c.params).rewards
            for setting in self.settings:
                try:
                    scenarios.get(setting).reward_set(rewards)
                except ValueError as exc:
                    raise ValueError(f"conditions: {c.name!r} params.rewards: {exc}") from None
        if self.within is not None:
            missing = [n for n in self.within if n not in names]
            if missing:
                raise ValueError(f"within: {', '.join(missing)} not among the conditions")
            if len(self.within) < 2:
                raise ValueError("within: a within-subject order needs at least two conditions")
        return self

    @model_validator(mode="after")
    def _texts_name_known_settings(self) -> StudyConfig:
        named = set(self.texts.setting_titles) | set(self.texts.choices)
        unknown = sorted(named - set(self.settings))
        if unknown:
            raise ValueError(f"texts: {', '.join(unknown)} not among the study's settings")
        return self

    @model_validator(mode="after")
    def _survey_and_checks_fit(self) -> StudyConfig:
        ids = [item.id for item in self.survey]
        if len(set(ids)) != len(ids):
            raise ValueError("survey: item ids must be unique")
        checks = self.attention_checks
        if checks is not None:
            if self.mode != "online":
                raise ValueError("attention_checks: attention checks are for online studies")
            if checks.setting is not None and checks.setting not in self.settings:
                raise ValueError(f"attention_checks: setting {checks.setting!r} is not in settings")
            if checks.positions and max(checks.positions) >= self.trials:
                raise ValueError(
                    f"attention_checks: positions must be below {self.trials} (the trials)"
                )
        return self

    @model_validator(mode="after")
    def _tracker_follows_a_walker(self) -> StudyConfig:
        if not self.in_person.tracker:
            return self
        if self.mode != "in-person":
            raise ValueError("in_person.tracker: a motion tracker is for in-person studies")
        cars = [s for s in self.settings if scenarios.get(s).human.kind == "car"]
        if cars:
            raise ValueError(
                f"in_person.tracker: a tracker follows a walking person, and in {', '.join(cars)} "
                "the person drives a car"
            )
        return self

    def placeholder_exits(self) -> list[str]:
        """The exits still showing the code a new study starts with."""
        used = [e for e in EXITS if e != "unsupported" or self.requirements is not None]
        return [e for e in used if getattr(self, e).code == PLACEHOLDER_CODES[e]]

    @property
    def trials(self) -> int:
        """Trials in a participant's schedule, attention checks included."""
        per_condition = len(self.settings) * self.trials_per_setting
        checks = self.attention_checks.count if self.attention_checks else 0
        return per_condition * (len(self.within) if self.within else 1) + checks


def validation_errors(exc: Exception) -> list[dict[str, str]]:
    """Field-by-field messages for a pydantic ``ValidationError``."""
    errors = getattr(exc, "errors", None)
    if errors is None:
        return [{"field": "", "message": str(exc)}]
    return [
        {
            "field": ".".join(str(p) for p in e["loc"]),
            "message": e["msg"].removeprefix("Value error, "),
        }
        for e in errors()
    ]
