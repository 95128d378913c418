"""The platform's tables (SQLAlchemy 2.0 typed models). Alembic migrations mirror these."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    BigInteger,
    CheckConstraint,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    TypeDecorator,
    UniqueConstraint,
    false,
)
from sqlalchemy.engine import Dialect
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship, validates

from server.study import steps
from server.study.steps import BaseStep

TRIAL_KINDS = ("online", "live", "simulated")
# A study is created as a draft (previews only) and opened explicitly; it never goes back.
STUDY_STATES = ("draft", "open", "paused", "closed")
ROLES = ("viewer", "editor", "owner")  # each may do what the ones before it may
PARTICIPANT_STATUSES = (
    "started", "consented", "screened-out", "in-progress", "completed", "withdrawn", "timed-out",
    "full", "unsupported",
)  # fmt: skip


class StepJSON(TypeDecorator[BaseStep]):
    """A participant's step (``study/steps.py``), stored as its JSON object and read back
    as its model, so a row never holds a step the journey does not know."""

    impl = JSON
    cache_ok = True

    def process_bind_param(self, value: BaseStep | dict[str, Any] | None, dialect: Dialect) -> Any:
        if value is None:
            return None
        return (value if isinstance(value, BaseStep) else steps.parse(value)).model_dump(
            mode="json"
        )

    def process_result_value(self, value: Any, dialect: Dialect) -> BaseStep | None:
        return None if value is None else steps.parse(value)


def utcnow() -> datetime:
    return datetime.now(UTC)


def _in(column: str, values: tuple[str, ...]) -> str:
    return f"{column} IN ({', '.join(repr(v) for v in values)})"


class Base(DeclarativeBase):
    # Named constraints, so migrations can alter them on every database.
    metadata = MetaData(
        naming_convention={
            "ix": "ix_%(column_0_label)s",
            "uq": "uq_%(table_name)s_%(column_0_N_name)s",
            "ck": "ck_%(table_name)s_%(constraint_name)s",
            "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
            "pk": "pk_%(table_name)s",
        }
    )
    type_annotation_map: ClassVar[dict[Any, Any]] = {dict[str, Any]: JSON, list[Any]: JSON}


class Study(Base):
    __tablename__ = "studies"
    __table_args__ = (CheckConstraint(_in("state", STUDY_STATES), name="study_state"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(100), unique=True)
    # The current configuration's number; the configurations themselves (the one place
    # they are stored) are the study's versions.
    version: Mapped[int] = mapped_column(Integer, default=1)
    state: Mapped[str] = mapped_column(String(16), default="draft")
    # Lets an experimenter run the study without counting as a participant.
    preview_key: Mapped[str] = mapped_column(String(64))
    # Bumped by every arrival: the row lock it takes serialises condition assignment.
    arrivals: Mapped[int] = mapped_column(Integer, default=0)
    # Arrival numbers (Latin-square rows, seeds) of participants deleted while the study
    # ran: the next arrivals take them again, so the counterbalancing stays complete.
    free_arrivals: Mapped[list[Any]] = mapped_column(JSON, default=list)
    # The key of the study's pseudonyms in exports (a keyed hash of each external id); it
    # never leaves the database, so a pseudonym cannot be turned back into the id.
    pseudonym_key: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    conditions: Mapped[list[Condition]] = relationship(
        back_populates="study", order_by="Condition.id"
    )
    versions: Mapped[list[StudyVersion]] = relationship(order_by="StudyVersion.version")

    def conditions_of(self, version: int) -> list[Condition]:
        return [c for c in self.conditions if c.version == version]


class StudyVersion(Base):
    """Every configuration a study has had; participants keep the version they started on."""

    __tablename__ = "study_versions"
    __table_args__ = (UniqueConstraint("study_id", "version"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer)
    config: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Condition(Base):
    """A condition of one version of a study, for participants to refer to: its planner
    and parameters are in that version's configuration."""

    __tablename__ = "conditions"
    __table_args__ = (UniqueConstraint("study_id", "version", "name"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    version: Mapped[int] = mapped_column(Integer, default=1)
    name: Mapped[str] = mapped_column(String(100))

    study: Mapped[Study] = relationship(back_populates="conditions")


class Participant(Base):
    __tablename__ = "participants"
    __table_args__ = (
        UniqueConstraint("study_id", "external_id"),
        UniqueConstraint("study_id", "arrival"),
        CheckConstraint(_in("status", PARTICIPANT_STATUSES), name="participant_status"),
        CheckConstraint("latin_row >= 0", name="latin_row_nonnegative"),
        Index("ix_participants_study_status", "study_id", "status"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    token: Mapped[str] = mapped_column(String(64), unique=True)
    external_id: Mapped[str | None] = mapped_column(String(200))
    external: Mapped[dict[str, Any]]
    arrival: Mapped[int] = mapped_column(Integer)
    # Given when the participant has passed the questions (None until then): a condition
    # slot and a Latin-square row, balanced among those who count; both go back to the
    # pool when their holder drops out.
    condition_id: Mapped[int | None] = mapped_column(ForeignKey("conditions.id"))
    latin_row: Mapped[int | None] = mapped_column(Integer)
    study_version: Mapped[int] = mapped_column(Integer, default=1)
    excluded: Mapped[bool] = mapped_column(default=False)
    status: Mapped[str] = mapped_column(String(16), default="started")
    step: Mapped[BaseStep] = mapped_column(StepJSON)  # checked when set (``_a_step``)
    schedule: Mapped[list[Any]]
    memory: Mapped[dict[str, Any]]
    score: Mapped[float] = mapped_column(Float, default=0.0)
    preview: Mapped[bool] = mapped_column(default=False)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    last_seen: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    # A live drive running in some worker holds the participant until then (or until it is
    # stored): no other page, in any worker, may start one meanwhile.
    driving_until: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    # The server process running that drive (``ServerInstance.id``): once it stops beating,
    # another process stores the drive as cut (``server.api.cut_drives``).
    driving_on: Mapped[str | None] = mapped_column(String(16))

    condition: Mapped[Condition | None] = relationship()

    @validates("step")
    def _a_step(self, key: str, value: BaseStep | dict[str, Any]) -> BaseStep:
        """A step of the journey (a dict is read as one): anything else is refused here,
        where it is set, not at the flush."""
        return value if isinstance(value, BaseStep) else steps.parse(value)


class Trial(Base):
    """One interaction of a participant, of one ``kind``: ``online`` (a clip, the
    participant's choice and its outcome), ``live`` (an in-person drive) or ``simulated``
    (``influence simulate --db``). ``choice`` and ``reaction_ms`` are the participant's
    own answer, so only online trials have them; who went first is in ``outcome``."""

    __tablename__ = "trials"
    # A request id is the participant's own: anyone else's is a new request of theirs.
    __table_args__ = (
        UniqueConstraint("participant_id", "index"),
        UniqueConstraint("participant_id", "request_id"),
        CheckConstraint(_in("kind", TRIAL_KINDS), name="trial_kind"),
        CheckConstraint(
            "(kind = 'online') = (choice IS NOT NULL AND reaction_ms IS NOT NULL)",
            name="trial_answer",
        ),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"))
    index: Mapped[int] = mapped_column(Integer)
    kind: Mapped[str] = mapped_column(String(16))
    setting: Mapped[str] = mapped_column(String(50))
    interaction: Mapped[int] = mapped_column(Integer)
    condition: Mapped[str] = mapped_column(String(100))
    seed: Mapped[int] = mapped_column(BigInteger)
    initial_state: Mapped[list[Any]]
    memory_before: Mapped[dict[str, Any]]
    memory_after: Mapped[dict[str, Any]]
    clip_hash: Mapped[str] = mapped_column(String(64))
    outcome_hash: Mapped[str] = mapped_column(String(64))
    choice: Mapped[str | None] = mapped_column(String(16), nullable=True)
    reaction_ms: Mapped[float | None] = mapped_column(Float, nullable=True)
    outcome: Mapped[dict[str, Any]]
    points: Mapped[float] = mapped_column(Float)
    running_score: Mapped[float] = mapped_column(Float)
    answered_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    request_id: Mapped[str] = mapped_column(String(64))
    # How the clip was seen, as the participant's page measured it (empty for bots and
    # live drives): display frame intervals while it played, frames dropped, time the
    # tab was hidden and window blurs during it, replays before the choice, the viewport.
    frame_median_ms: Mapped[float | None] = mapped_column(Float)
    frame_p95_ms: Mapped[float | None] = mapped_column(Float)
    frame_max_ms: Mapped[float | None] = mapped_column(Float)
    dropped_frames: Mapped[int | None] = mapped_column(Integer)
    hidden_ms: Mapped[float | None] = mapped_column(Float)
    blur_events: Mapped[int | None] = mapped_column(Integer)
    replays: Mapped[int | None] = mapped_column(Integer)
    viewport_w: Mapped[int | None] = mapped_column(Integer)
    viewport_h: Mapped[int | None] = mapped_column(Integer)
    device_pixel_ratio: Mapped[float | None] = mapped_column(Float)
    # An attention check: a clip whose right answer was stated on screen. It changes
    # neither the score nor the robot's memory, and analyses leave it out by default.
    attention: Mapped[bool] = mapped_column(default=False, server_default=false())
    attention_correct: Mapped[bool | None]


QUALITY_COLUMNS = (
    "frame_median_ms", "frame_p95_ms", "frame_max_ms", "dropped_frames", "hidden_ms",
    "blur_events", "replays", "viewport_w", "viewport_h", "device_pixel_ratio",
)  # fmt: skip


class Trajectory(Base):
    """A trial's whole interaction step by step: what driving cloning learns from.

    Simulated runs (``influence simulate``) and in-person trials store one
    per trial: ``states`` (T + 1, 2, 4) and ``controls`` (T, 2, 2), robot
    then human; ``tick_ms`` the wall-clock time of each step where it was
    driven live; ``complete`` false when the interaction was cut short.
    """

    __tablename__ = "trajectories"

    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trials.id", ondelete="CASCADE"), unique=True)
    dt: Mapped[float] = mapped_column(Float)
    states: Mapped[list[Any]]
    controls: Mapped[list[Any]]
    tick_ms: Mapped[list[Any] | None] = mapped_column(JSON, nullable=True)
    late_ticks: Mapped[int] = mapped_column(Integer, default=0)
    complete: Mapped[bool] = mapped_column(default=True)

    trial: Mapped[Trial] = relationship()


class SurveyResponse(Base):
    """One answer to a post-study survey item (answers have no correct value)."""

    __tablename__ = "survey_responses"
    __table_args__ = (UniqueConstraint("participant_id", "item"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"))
    item: Mapped[str] = mapped_column(String(100))
    answer: Mapped[str | None] = mapped_column(Text)  # None: an optional item left blank
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class QuestionResponse(Base):
    __tablename__ = "question_responses"
    __table_args__ = (
        UniqueConstraint("participant_id", "question", "attempt"),
        UniqueConstraint("participant_id", "request_id"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    participant_id: Mapped[int] = mapped_column(ForeignKey("participants.id", ondelete="CASCADE"))
    question: Mapped[str] = mapped_column(String(100))
    attempt: Mapped[int] = mapped_column(Integer)
    answer: Mapped[str] = mapped_column(Text)
    correct: Mapped[bool]
    request_id: Mapped[str] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Event(Base):
    """Append-only log of everything that happened in a study."""

    __tablename__ = "events"
    __table_args__ = (UniqueConstraint("participant_id", "request_id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    # Deleting a participant (on request) deletes their events with them.
    participant_id: Mapped[int | None] = mapped_column(
        ForeignKey("participants.id", ondelete="CASCADE")
    )
    kind: Mapped[str] = mapped_column(String(50))
    data: Mapped[dict[str, Any]]
    request_id: Mapped[str | None] = mapped_column(String(64))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class Experimenter(Base):
    __tablename__ = "experimenters"

    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(100), unique=True)
    password_hash: Mapped[str] = mapped_column(String(200))
    # Admins create accounts and studies, and act as the owner of every study.
    is_admin: Mapped[bool] = mapped_column(default=False)
    # Set by an admin's reset (a temporary password): until the account has chosen its own,
    # it may do nothing but change it.
    must_change_password: Mapped[bool] = mapped_column(default=False, server_default=false())
    # A disabled account signs in nowhere; disabling it revoked every token it had.
    disabled_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class ApiToken(Base):
    """A bearer token of an experimenter; only its SHA-256 is stored.

    It is good until ``expires_at`` unless revoked (signing out revokes it).
    """

    __tablename__ = "api_tokens"

    id: Mapped[int] = mapped_column(primary_key=True)
    experimenter_id: Mapped[int] = mapped_column(ForeignKey("experimenters.id", ondelete="CASCADE"))
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    expires_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    revoked_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))

    experimenter: Mapped[Experimenter] = relationship()


class StudyRole(Base):
    """What one experimenter may do in one study: viewer, editor or owner."""

    __tablename__ = "study_roles"
    __table_args__ = (
        UniqueConstraint("study_id", "experimenter_id"),
        CheckConstraint(_in("role", ROLES), name="role"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    experimenter_id: Mapped[int] = mapped_column(ForeignKey("experimenters.id", ondelete="CASCADE"))
    role: Mapped[str] = mapped_column(String(16))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)

    experimenter: Mapped[Experimenter] = relationship()


class AuditEntry(Base):
    """Who changed what in a study, and when: configuration, state, exclusions,
    collaborators, deletions, raw-id exports. Written in the change's own transaction.
    Changes to accounts (passwords, resets, disabling) have no study (``study_id`` empty).

    ``actor`` is the account's name at the time (or ``cli:<user>`` for the command
    line), kept when the account is gone.
    """

    __tablename__ = "audit_log"
    __table_args__ = (Index("ix_audit_log_study_id_id", "study_id", "id"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    study_id: Mapped[int | None] = mapped_column(ForeignKey("studies.id", ondelete="CASCADE"))
    actor_id: Mapped[int | None] = mapped_column(
        ForeignKey("experimenters.id", ondelete="SET NULL")
    )
    actor: Mapped[str] = mapped_column(String(120))
    action: Mapped[str] = mapped_column(String(50))
    data: Mapped[dict[str, Any]]
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)


class SignInAttempt(Base):
    """A sign-in that has not (yet) succeeded, for the per-account and per-address limit.

    Written before the password is checked and removed when it matches, so
    concurrent guesses count too; rows older than the window are pruned.
    """

    __tablename__ = "sign_in_attempts"
    __table_args__ = (
        Index("ix_sign_in_attempts_username_at", "username", "at"),
        Index("ix_sign_in_attempts_address_at", "address", "at"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    username: Mapped[str] = mapped_column(String(100))
    address: Mapped[str] = mapped_column(String(100))
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class ServerInstance(Base):
    """A server process serving this database, alive while its heartbeat is recent
    (``server.store.instances``). Several may serve one database, on several hosts."""

    __tablename__ = "server_instances"

    id: Mapped[str] = mapped_column(String(16), primary_key=True)
    host: Mapped[str] = mapped_column(String(255))
    pid: Mapped[int] = mapped_column(Integer)
    started_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    beat_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
