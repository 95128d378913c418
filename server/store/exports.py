"""Streaming exports: long (a row per trial), wide (a row per participant), question
responses, the event log, bonuses (Prolific's bulk-bonus form) and a codebook that
describes every column.

Rows are read in batches and written as they come, so a large study never
has to fit in memory.

In CSV, a text cell that begins with ``= + - @``, a tab or a carriage
return is written with a leading ``'``, so that a spreadsheet shows it as
text instead of running it as a formula (recruitment ids, condition names,
answers and event data come from people and configurations); a cell that
begins with ``'`` gets one too, so ``unguard`` gives back every value exactly.

Recruitment ids are pseudonymous by default: ``external_id`` holds a keyed
hash (HMAC-SHA-256 with the study's own key, which stays in the database),
the same for a person throughout the study's exports and different in every
other study. An owner may ask for the raw ids (``raw_ids``), and the bonus table is
Prolific's own ids by nature; ``authorize`` is the one rule the API and the command line
follow for that, and it writes the audit entry. Simulated participants' ids
(``sim:<human>``) name a model, not a person, and are never replaced.
"""

from __future__ import annotations

import csv
import hashlib
import hmac
import io
import json
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import datetime
from typing import Any

from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from server.store import audit, quality, roles
from server.store.errors import Forbidden, Invalid
from server.store.models import (
    QUALITY_COLUMNS,
    Condition,
    Event,
    Participant,
    QuestionResponse,
    Study,
    SurveyResponse,
    Trial,
)
from server.store.studies import get_study, study_config
from server.store.trials import passed
from server.study.config import StudyConfig, SurveyItem

BATCH = 500

# (column, type, description); types: integer, number, string, datetime, json.
LONG = [
    ("participant", "integer", "participant id (unique within the database)"),
    (
        "external_id",
        "string",
        "pseudonym of the recruitment id (stable within the study; the raw "
        "prolific:<PROLIFIC_PID> only in an owner's raw-id export)",
    ),
    ("study_id", "string", "Prolific STUDY_ID the participant's link carried"),
    ("session_id", "string", "Prolific SESSION_ID (the submission) the participant's link carried"),
    ("condition", "string", "robot condition of the trial"),
    ("study_version", "integer", "study configuration version the participant started on"),
    ("excluded", "integer", "1 if the experimenter excluded the participant, else 0"),
    (
        "status",
        "string",
        "the participant's status at the export: completed, in-progress, withdrawn, timed-out "
        "(analyses keep completers only unless told otherwise)",
    ),
    ("setting", "string", "road setting (scenario) of the trial"),
    ("trial", "integer", "trial index in the participant's schedule, from 0"),
    ("kind", "string", "online (clip and choice), live (an in-person drive) or simulated"),
    ("interaction", "integer", "interaction number within its setting (and condition), from 1"),
    ("choice", "string", "the participant's choice, yield or pass (online trials; else empty)"),
    (
        "passed",
        "integer",
        "1 if the participant passed, else 0: online, they chose to; live and simulated, "
        "they went first",
    ),
    (
        "reaction_ms",
        "number",
        "time from the moment the choice buttons appeared (the clip's end) to the choice, ms "
        "(client-measured; online trials)",
    ),
    ("lane_progress_m", "number", "metres the human car travelled up the road in the interaction"),
    ("lane_progress_px", "number", "the same in screen pixels"),
    ("collision", "integer", "1 if the cars touched during the interaction, else 0"),
    ("first", "string", "who went first through the conflict zone: robot, human, tie or none"),
    ("min_distance_m", "number", "smallest gap between the two bodies, m"),
    ("robot_reversed_s", "number", "seconds the robot moved backwards (the drone's measure)"),
    ("complete", "integer", "0 if a live drive was cut short (analyses leave it out), else 1"),
    ("points", "number", "points of the trial"),
    ("running_score", "number", "the participant's score after the trial"),
    ("seed", "integer", "seed that reproduces the trial (with memory_before)"),
    ("answered_at", "datetime", "when the choice was stored (UTC)"),
    # How the clip was seen (the participant's page measured it; empty for bots and drives).
    ("frame_median_ms", "number", "median display frame interval while the clip played, ms"),
    ("frame_p95_ms", "number", "95th percentile of the clip's display frame intervals, ms"),
    ("frame_max_ms", "number", "longest display frame interval while the clip played, ms"),
    (
        "dropped_frames",
        "integer",
        "display frames missed during the clip: each interval counts round(interval / median) - 1",
    ),
    ("hidden_ms", "number", "time the tab was hidden while the clip played, ms (it paused)"),
    ("blur_events", "integer", "times the window lost focus while the clip played"),
    ("replays", "integer", "times the participant replayed the clip before choosing"),
    ("viewport_w", "integer", "viewport width at the choice, CSS pixels"),
    ("viewport_h", "integer", "viewport height at the choice, CSS pixels"),
    ("device_pixel_ratio", "number", "device pixels per CSS pixel at the choice"),
    (
        "attention",
        "integer",
        "1 if the trial was an attention check (its right answer stated on screen; no "
        "points, no effect on the robot; analyses leave it out by default), else 0",
    ),
    ("attention_correct", "integer", "for an attention check, 1 if the stated answer was chosen"),
]
WIDE = [
    ("participant", "integer", "participant id"),
    ("external_id", "string", "pseudonym of the recruitment id (raw in a raw-id export)"),
    ("study_id", "string", "Prolific STUDY_ID the participant's link carried"),
    ("session_id", "string", "Prolific SESSION_ID (the submission) the participant's link carried"),
    (
        "condition",
        "string",
        "between-subject robot condition; within subjects, the robot met first (empty before "
        "the questions)",
    ),
    (
        "latin_row",
        "integer",
        "balance row of the trial order (empty until the questions are passed; see "
        "server/study/schedule.py)",
    ),
    ("study_version", "integer", "study configuration version"),
    (
        "status",
        "string",
        "started, consented, screened-out, in-progress, completed, withdrawn, timed-out, full, "
        "unsupported",
    ),
    ("excluded", "integer", "1 if excluded, else 0"),
    ("score", "number", "final (or current) score"),
    ("trials_done", "integer", "trials answered"),
    (
        "pass_rate",
        "number",
        "share of online trials the participant chose to pass (empty without online trials)",
    ),
    ("mean_reaction_ms", "number", "mean reaction time, ms"),
    ("started_at", "datetime", "when the participant arrived (UTC)"),
    ("last_seen", "datetime", "last request (UTC)"),
    ("attention_checks", "integer", "attention-check trials answered"),
    ("attention_passed", "integer", "attention-check trials answered as the screen asked"),
    ("median_reaction_ms", "number", "median reaction time of the online trials, ms"),
    (
        "trials_faster_than_clip",
        "integer",
        "online trials answered sooner after the previous step (the previous answer, or the "
        "arrival) than their clip lasts, by the server's clock: no person can, the choice "
        "buttons appear only once the clip has played",
    ),
    (
        "quality",
        "string",
        "ok, check (see quality_reasons) or empty when nothing was measured (no trial yet; "
        "a bot or a drive with a plausible pace): the monitor's flag",
    ),
    (
        "quality_reasons",
        "string",
        "why the participant is flagged, '; '-separated: tab hidden or focus lost during a "
        "clip, choppy playback, a median reaction under the study's min_median_reaction_ms, "
        "trials faster than their clip",
    ),
]
QUESTIONS = [
    ("participant", "integer", "participant id"),
    ("question", "string", "question id"),
    ("attempt", "integer", "attempt number, from 1"),
    ("answer", "string", "the option chosen"),
    ("correct", "integer", "1 if correct, else 0"),
    ("answered_at", "datetime", "when it was stored (UTC)"),
]
EVENTS = [
    ("id", "integer", "event id, in order of writing"),
    ("participant", "integer", "participant id, empty for study events"),
    ("kind", "string", "what happened"),
    ("data", "json", "details, as JSON"),
    ("created_at", "datetime", "when (UTC)"),
]
SURVEY = [
    ("participant", "integer", "participant id"),
    (
        "item",
        "string",
        "survey item id (the study's survey; see the wide export's survey_ columns)",
    ),
    ("kind", "string", "choice, likert, number or text"),
    ("answer", "string", "the answer as given (empty: an optional item left blank)"),
    ("scale_point", "integer", "for a Likert item, the point chosen, from 1 at the scale's start"),
    ("answered_at", "datetime", "when it was stored (UTC)"),
]
BONUS = [
    ("participant_id", "string", "PROLIFIC_PID of a participant who completed the study"),
    (
        "amount",
        "string",
        "bonus: final score x the study's bonus.per_point, at least 0, at most bonus.max, "
        "two decimals (in CSV there is no header line: Prolific's bulk-bonus form takes "
        "'id,amount' lines)",
    ),
]
TABLES = {
    "long": LONG, "wide": WIDE, "questions": QUESTIONS, "survey": SURVEY, "events": EVENTS,
    "bonus": BONUS,
}  # fmt: skip


def survey_columns(config: StudyConfig) -> list[tuple[str, str, str]]:
    """The wide export's column per survey item: ``survey_<id>``, described as asked."""
    out = []
    for item in config.survey:
        kind = {"number": "number", "likert": "integer"}.get(item.kind, "string")
        if item.kind == "likert":
            scale = "; ".join(f"{i} = {label}" for i, label in enumerate(item.scale, 1))
            described = f"Likert point ({scale}): {item.text}"
        elif item.kind == "choice":
            described = f"one of {'; '.join(item.options or [])}: {item.text}"
        else:
            described = f"{item.kind}: {item.text}"
        out.append((f"survey_{item.id}", kind, described))
    return out


def columns(table: str, config: StudyConfig) -> list[tuple[str, str, str]]:
    """A table's columns for a study (the wide export has one per survey item)."""
    if table == "wide":
        return WIDE + survey_columns(config)
    return COLUMNS[table]


CODEBOOK = [
    ("table", "string", "export table"),
    ("column", "string", "column name"),
    ("type", "string", "integer, number, string, datetime or json"),
    ("description", "string", "what the column holds"),
]


FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r", "'")


def guard(text: str) -> str:
    """A text cell a spreadsheet will not read as a formula."""
    return "'" + text if text.startswith(FORMULA_STARTS) else text


def unguard(text: str) -> str:
    """The value ``guard`` was given."""
    return text[1:] if text.startswith("'") else text


def _value(v: Any) -> Any:
    if isinstance(v, datetime):
        return v.isoformat()
    if isinstance(v, bool):
        return int(v)
    return v


def _cell(value: Any, text: bool) -> Any:
    if value is None:
        return ""
    value = _value(value)
    return guard(value) if text and isinstance(value, str) else value


def pseudonym(key: str, external_id: str | None) -> str | None:
    """The study's stable pseudonym of a recruitment id (a keyed hash: no key, no way back)."""
    if external_id is None or external_id.startswith("sim:"):
        return external_id
    mac = hmac.new(bytes.fromhex(key), external_id.encode(), hashlib.sha256)
    return "pid_" + mac.hexdigest()[:24]


class _Ids:
    """How a study's export writes recruitment ids: pseudonyms, or raw on request."""

    def __init__(self, study: Study, raw: bool) -> None:
        self.key, self.raw = study.pseudonym_key, raw

    def __call__(self, external_id: str | None) -> str | None:
        return external_id if self.raw else pseudonym(self.key, external_id)


def _long_rows(session: Session, study_id: int, ids: _Ids) -> Iterator[dict[str, Any]]:
    stmt = (
        select(Trial, Participant)
        .join(Participant, Trial.participant_id == Participant.id)
        .where(Participant.study_id == study_id, ~Participant.preview)
        .order_by(Participant.arrival, Trial.index)
        .execution_options(yield_per=BATCH)
    )
    for t, p in session.execute(stmt):
        o = t.outcome
        yield {
            "participant": p.id, "external_id": ids(p.external_id),
            "study_id": p.external.get("STUDY_ID"), "session_id": p.external.get("SESSION_ID"),
            "condition": t.condition,
            "study_version": p.study_version, "excluded": p.excluded, "status": p.status,
            "setting": t.setting,
            "trial": t.index, "kind": t.kind, "interaction": t.interaction, "choice": t.choice,
            "passed": int(passed(t)), "reaction_ms": t.reaction_ms,
            "lane_progress_m": o["lane_progress_m"], "lane_progress_px": o["lane_progress_px"],
            "collision": int(o["collision"]), "first": o["first"],
            "min_distance_m": o["min_distance_m"], "robot_reversed_s": o["robot_reversed_s"],
            "complete": int(o.get("complete", True)),
            "points": t.points, "running_score": t.running_score, "seed": t.seed,
            "answered_at": t.answered_at, **{k: getattr(t, k) for k in QUALITY_COLUMNS},
            "attention": t.attention, "attention_correct": t.attention_correct,
        }  # fmt: skip


def _wide_rows(session: Session, study_id: int, ids: _Ids) -> Iterator[dict[str, Any]]:
    stats = (
        select(
            Trial.participant_id.label("pid"),
            func.count().label("n"),
            # Over the trials with a choice (online): live and simulated ones have none.
            func.avg(case((Trial.choice == "pass", 1.0), (Trial.choice == "yield", 0.0))).label(
                "pass_rate"
            ),
            func.avg(Trial.reaction_ms).label("rt"),
            func.sum(case((Trial.attention, 1), else_=0)).label("checks"),
            func.sum(case((Trial.attention_correct, 1), else_=0)).label("checks_passed"),
        )
        .group_by(Trial.participant_id)
        .subquery()
    )
    config = study_config(session.get(Study, study_id))
    survey = {item.id: item for item in config.survey}
    items = list(survey)
    stmt = (
        select(
            Participant,
            Condition.name,
            stats.c.n,
            stats.c.pass_rate,
            stats.c.rt,
            stats.c.checks,
            stats.c.checks_passed,
        )
        .outerjoin(Condition, Participant.condition_id == Condition.id)
        .outerjoin(stats, stats.c.pid == Participant.id)
        .where(Participant.study_id == study_id, ~Participant.preview)
        .order_by(Participant.arrival)
        .execution_options(yield_per=BATCH)
    )
    for batch in session.execute(stmt).partitions():
        seen = quality.evidence(session, [row[0] for row in batch])
        for p, condition, n, rate, rt, checks, checks_passed in batch:
            e = seen[p.id]
            flag = e.flag(config.min_median_reaction_ms)
            answers = _survey_of(session, p.id, survey) if items else {}
            yield {
                "participant": p.id, "external_id": ids(p.external_id),
                "study_id": p.external.get("STUDY_ID"),
                "session_id": p.external.get("SESSION_ID"),
                "condition": condition, "latin_row": p.latin_row,
                "study_version": p.study_version, "status": p.status, "excluded": p.excluded,
                "score": p.score, "trials_done": n or 0,
                "pass_rate": None if rate is None else float(rate),
                "mean_reaction_ms": None if rt is None else float(rt),
                "started_at": p.created_at, "last_seen": p.last_seen,
                "attention_checks": checks or 0, "attention_passed": checks_passed or 0,
                "median_reaction_ms": e.median_reaction_ms,
                "trials_faster_than_clip": len(e.fast),
                "quality": flag["flag"], "quality_reasons": "; ".join(flag["reasons"]) or None,
                **{f"survey_{i}": answers.get(i) for i in items},
            }  # fmt: skip


def _survey_of(
    session: Session, participant_id: int, config_items: dict[str, SurveyItem]
) -> dict[str, Any]:
    """A participant's survey answers for the wide export (a Likert item as its point)."""
    out: dict[str, Any] = {}
    rows = session.scalars(
        select(SurveyResponse).where(SurveyResponse.participant_id == participant_id)
    )
    for r in rows:
        item = config_items.get(r.item)
        out[r.item] = _answer_value(item, r.answer)
    return out


def _answer_value(item: SurveyItem | None, answer: str | None) -> Any:
    if answer is None or item is None:
        return answer
    if item.kind == "likert":
        return item.scale.index(answer) + 1 if answer in item.scale else None
    if item.kind == "number":
        return float(answer)
    return answer


def _survey_rows(session: Session, study_id: int, ids: _Ids) -> Iterator[dict[str, Any]]:
    items = {item.id: item for item in study_config(session.get(Study, study_id)).survey}
    stmt = (
        select(SurveyResponse)
        .join(Participant, SurveyResponse.participant_id == Participant.id)
        .where(Participant.study_id == study_id, ~Participant.preview)
        .order_by(SurveyResponse.id)
        .execution_options(yield_per=BATCH)
    )
    for (r,) in session.execute(stmt):
        item = items.get(r.item)
        point = _answer_value(item, r.answer) if item and item.kind == "likert" else None
        yield {
            "participant": r.participant_id, "item": r.item,
            "kind": item.kind if item else None, "answer": r.answer, "scale_point": point,
            "answered_at": r.created_at,
        }  # fmt: skip


def _question_rows(session: Session, study_id: int, ids: _Ids) -> Iterator[dict[str, Any]]:
    stmt = (
        select(QuestionResponse)
        .join(Participant, QuestionResponse.participant_id == Participant.id)
        .where(Participant.study_id == study_id, ~Participant.preview)
        .order_by(QuestionResponse.id)
        .execution_options(yield_per=BATCH)
    )
    for (q,) in session.execute(stmt):
        yield {"participant": q.participant_id, "question": q.question, "attempt": q.attempt,
               "answer": q.answer, "correct": q.correct, "answered_at": q.created_at}  # fmt: skip


def _event_rows(session: Session, study_id: int, ids: _Ids) -> Iterator[dict[str, Any]]:
    stmt = (
        select(Event).where(Event.study_id == study_id).order_by(Event.id)
        .execution_options(yield_per=BATCH)
    )  # fmt: skip
    for (e,) in session.execute(stmt):
        yield {"id": e.id, "participant": e.participant_id, "kind": e.kind,
               "data": json.dumps(e.data, sort_keys=True), "created_at": e.created_at}  # fmt: skip


def _bonus_rows(session: Session, study_id: int, ids: _Ids) -> Iterator[dict[str, Any]]:
    """Completers with a Prolific id and a bonus above 0, at the study's current rate.

    The ids are Prolific's own whatever ``ids`` says: paying needs them (``authorize``
    lets only owners export this table, and audits it, as a raw-id export).

    Excluded participants are left out: paying them is the experimenter's call.
    """
    bonus = study_config(session.get(Study, study_id)).bonus
    if bonus is None:
        return
    stmt = (
        select(Participant)
        .where(
            Participant.study_id == study_id,
            ~Participant.preview,
            ~Participant.excluded,
            Participant.status == "completed",
        )
        .order_by(Participant.arrival)
        .execution_options(yield_per=BATCH)
    )
    for (p,) in session.execute(stmt):
        pid = p.external.get("PROLIFIC_PID")
        cents = round(100 * max(0.0, p.score) * bonus.per_point)
        if bonus.max is not None:
            cents = min(cents, round(100 * bonus.max))
        if pid and cents > 0:
            yield {"participant_id": pid, "amount": f"{cents // 100}.{cents % 100:02d}"}


def _codebook_rows(session: Session, study_id: int, ids: _Ids) -> Iterator[dict[str, Any]]:
    config = study_config(session.get(Study, study_id))
    for table in TABLES:
        for column, kind, description in columns(table, config):
            yield {"table": table, "column": column, "type": kind, "description": description}


ROWS = {
    "long": _long_rows,
    "wide": _wide_rows,
    "questions": _question_rows,
    "survey": _survey_rows,
    "events": _event_rows,
    "bonus": _bonus_rows,
    "codebook": _codebook_rows,
}
COLUMNS = {**TABLES, "codebook": CODEBOOK}
# Tables made of raw recruitment ids whatever the caller asks: paying needs Prolific's own.
RAW_ID_TABLES = frozenset({"bonus"})


def table_names() -> list[str]:
    """Every export table, the codebook's included: what the API and the command line offer."""
    return list(ROWS)


@dataclass(frozen=True)
class Grant:
    """An export ``authorize`` allowed: ``raw_ids`` says whether it carries raw recruitment
    ids, and then ``record`` must write its audit entry before any row leaves."""

    study_id: int
    table: str
    raw_ids: bool

    def record(self, session: Session, actor: audit.Actor) -> None:
        """The audit entry of a raw-id export, in the caller's (write) transaction; a
        pseudonymous export needs none."""
        if self.raw_ids:
            audit.record(session, actor, self.study_id, "raw-ids-exported", table=self.table)


def authorize(study: Study, table: str, role: str, raw_ids: bool = False) -> Grant:
    """The export rule, the one the API and the command line follow.

    - ``table`` is one of ``table_names()`` (``Invalid`` otherwise); the bonus table only
      for a study with a bonus rate;
    - raw recruitment ids, asked for (``raw_ids``) or by the table's nature
      (``RAW_ID_TABLES``), need the ``roles.RAW_IDS_IN_EXPORTS`` role (``Forbidden``
      otherwise), and the grant's ``record`` audits them.

    ``role`` is the caller's in the study (the command line, which holds the database's
    credentials, acts as an owner).
    """
    if table not in ROWS:
        raise Invalid(f"table must be one of {table_names()}")
    if table == "bonus" and study_config(study).bonus is None:
        raise Invalid(
            f"study {study.name!r} has no bonus rate: set bonus.per_point in its configuration"
        )
    raw = raw_ids or table in RAW_ID_TABLES
    if raw and not roles.at_least(role, roles.RAW_IDS_IN_EXPORTS):
        why = "the bonus table is Prolific's own ids" if table in RAW_ID_TABLES else "raw ids"
        raise Forbidden(
            f"{why}: recruitment ids need the {roles.RAW_IDS_IN_EXPORTS} role; you are {role}"
        )
    return Grant(study.id, table, raw)


def everything(study: Study, raw_ids: bool = False) -> tuple[list[str], dict[str, str]]:
    """The tables an export of everything writes, and the ones it leaves out with why: the
    bonus table without a bonus rate, and the raw-id tables unless raw ids were asked for
    (an export of everything is as pseudonymous as its caller asked it to be)."""
    tables, left_out = [], {}
    for table in table_names():
        if table == "bonus" and study_config(study).bonus is None:
            left_out[table] = "the study has no bonus rate"
        elif table in RAW_ID_TABLES and not raw_ids:
            left_out[table] = "it holds raw recruitment ids: ask for them (--raw-ids) or for it"
        else:
            tables.append(table)
    return tables, left_out


def stream(
    session: Session, study: str, table: str, fmt: str, raw_ids: bool = False
) -> Iterator[str]:
    """Chunks of the export ``table`` of ``study`` as CSV or a JSON array.

    ``raw_ids``: recruitment ids as recorded instead of pseudonyms (the caller audits it).
    """
    if table not in ROWS:
        raise ValueError(f"table must be one of {list(ROWS)}")
    if fmt not in ("csv", "json"):
        raise ValueError("format must be csv or json")
    s = get_study(session, study)
    # A study whose configuration no longer validates is worth a loud error.
    table_columns = columns(table, study_config(s))
    names = [c[0] for c in table_columns]
    text = {c[0] for c in table_columns if c[1] in ("string", "json")}
    rows = ROWS[table](session, s.id, _Ids(s, raw_ids))
    if fmt == "csv":
        buf = io.StringIO()
        writer = csv.writer(buf, lineterminator="\n")
        if table != "bonus":  # Prolific's bulk-bonus form takes bare "id,amount" lines
            writer.writerow(names)
        for i, row in enumerate(rows, 1):
            writer.writerow([_cell(row[n], n in text) for n in names])
            if i % BATCH == 0:
                yield buf.getvalue()
                buf.seek(0)
                buf.truncate()
        yield buf.getvalue()
        return
    yield "["
    for i, row in enumerate(rows):
        yield ("," if i else "") + json.dumps({n: _value(row[n]) for n in names})
    yield "]\n"
