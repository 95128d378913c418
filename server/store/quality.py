"""Whether a participant's answers look like a person watching the clips: the quality flags
the monitor shows and the wide export carries, worked out in one place.

Two kinds of evidence, both from columns every online trial already has:

- how the clips were seen, as the participant's page measured it (tab hidden, window
  blurred, choppy playback); a bot's or a drive's trials have no such measurements;
- whether the pace is humanly possible: a **median reaction time** under the study's
  floor (``min_median_reaction_ms``), or a **trial answered sooner than its clip lasts**.
  The choice buttons appear only when the clip has played, so the time from the previous
  step (the previous answer, or the arrival for the first trial) to the answer, both
  stamped by the server's clock, can never be shorter than the clip; the reaction time
  is the page's own report and can be anything a script sends.

The pace check is deliberately lenient: between two answers a person also watches the
previous trial's outcome, so a real participant is seconds above the bound.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import Float, case, cast, func, or_, select
from sqlalchemy.orm import Session

from server.sim import scenarios
from server.store.models import Participant, Trial

# A clip played with a 95th-percentile frame interval above this looked choppy (20 fps).
CHOPPY_P95_MS = 50.0


def clip_seconds(setting: str) -> float | None:
    """How long a setting's clip plays before the choice buttons appear (None: unknown)."""
    if setting not in scenarios.names():  # no longer registered: no bound to check
        return None
    sc = scenarios.get(setting)
    return sc.clip_steps * sc.dt


@dataclass
class Evidence:
    """What one participant's trials say: ``fast`` lists (trial index, seconds from the
    previous step to the answer, the clip's seconds) for each trial answered too soon."""

    trials: int = 0
    measured: int = 0  # trials the page measured (frame intervals present)
    hidden_ms: float | None = None
    blurs: int | None = None
    p95_ms: float | None = None
    mean_reaction_ms: float | None = None  # over the online trials
    median_reaction_ms: float | None = None
    fast: list[tuple[int, float, float]] = field(default_factory=list)

    def flag(self, floor_ms: float | None) -> dict[str, Any]:
        """ "ok", "check" (with the reasons) or None when nothing was measured (no trial
        yet; or a bot or a drive, whose pace was plausible)."""
        reasons = []
        if self.hidden_ms:
            reasons.append(f"tab hidden during a clip (up to {self.hidden_ms / 1000:.1f} s)")
        if self.blurs:
            s = "s" if self.blurs > 1 else ""
            reasons.append(f"window lost focus {self.blurs} time{s} during clips")
        if self.p95_ms is not None and self.p95_ms > CHOPPY_P95_MS:
            reasons.append(f"choppy playback (95th-percentile frame {self.p95_ms:.0f} ms)")
        rt = self.median_reaction_ms
        if floor_ms is not None and rt is not None and rt < floor_ms:
            reasons.append(
                f"median reaction {rt:.0f} ms, under the study's floor of {floor_ms:.0f} ms"
            )
        if self.fast:
            _, gap, clip = min(self.fast, key=lambda f: f[1])
            shown = math.floor(gap * 100) / 100  # never rounded up to the clip's length
            reasons.append(
                f"{len(self.fast)} of {self.trials} trials answered sooner than their clip "
                f"lasts (the fastest {shown:.2f} s after the step before, for a {clip:.1f} s "
                "clip)"
            )
        if reasons:
            return {"flag": "check", "reasons": reasons}
        return {"flag": "ok" if self.measured else None, "reasons": []}


def evidence(session: Session, people: Sequence[Participant]) -> dict[int, Evidence]:
    """Each participant's ``Evidence`` (by id).

    Three queries whatever their number, each answering a row or two per participant (and
    one per trial answered too soon): the monitor asks for a page of up to 500 people every
    few seconds, and reading every trial row into Python made that several times slower.
    """
    ids = [p.id for p in people]
    out = {pid: Evidence() for pid in ids}
    if not ids:
        return out
    mine = Trial.participant_id.in_(ids)
    for pid, n, measured, hidden, blurs, p95, mean_rt in session.execute(
        select(
            Trial.participant_id,
            func.count(),
            func.count(Trial.frame_p95_ms),
            func.max(Trial.hidden_ms),
            func.sum(Trial.blur_events),
            func.max(Trial.frame_p95_ms),
            func.avg(Trial.reaction_ms),  # only online trials have one
        )
        .where(mine)
        .group_by(Trial.participant_id)
    ):
        e = out[pid]
        e.trials, e.measured, e.hidden_ms, e.blurs, e.p95_ms = n, measured, hidden, blurs, p95
        e.mean_reaction_ms = None if mean_rt is None else round(float(mean_rt), 1)
    for pid, median_rt in session.execute(_medians(mine)):
        out[pid].median_reaction_ms = round(float(median_rt), 1)
    for pid, index, gap, clip in session.execute(_too_fast(session, mine)):
        out[pid].fast.append((index, round(float(gap), 3), float(clip)))
    return out


def _medians(mine: Any) -> Any:
    """(participant, median reaction ms): the middle one or two of each one's reaction
    times in order (SQLite has no median; this is the same on both databases)."""
    ranked = (
        select(
            Trial.participant_id.label("pid"),
            Trial.reaction_ms.label("rt"),
            func.row_number()
            .over(partition_by=Trial.participant_id, order_by=Trial.reaction_ms)
            .label("rank"),
            func.count().over(partition_by=Trial.participant_id).label("n"),
        )
        .where(mine, Trial.reaction_ms.is_not(None))
        .subquery()
    )
    middle = or_(ranked.c.rank == (ranked.c.n + 1) // 2, ranked.c.rank == ranked.c.n // 2 + 1)
    return select(ranked.c.pid, func.avg(ranked.c.rt)).where(middle).group_by(ranked.c.pid)


def _too_fast(session: Session, mine: Any) -> Any:
    """(participant, trial index, seconds from the step before, clip seconds) of each
    online trial answered sooner after the step before than its clip lasts."""
    known = {name: clip_seconds(name) for name in scenarios.names()}
    at = _seconds(session, Trial.answered_at)
    before = func.lag(at).over(partition_by=Trial.participant_id, order_by=Trial.index)
    paced = (
        select(
            Trial.participant_id.label("pid"),
            Trial.index.label("index"),
            Trial.kind.label("kind"),
            (at - func.coalesce(before, _seconds(session, Participant.created_at))).label("gap"),
            case(known, value=Trial.setting, else_=None).label("clip"),
        )
        .join(Participant, Participant.id == Trial.participant_id)
        .where(mine)
        .subquery()
    )
    return (
        select(paced.c.pid, paced.c.index, paced.c.gap, paced.c.clip)
        # Half a millisecond of slack: SQLite's times are to the millisecond.
        .where(paced.c.kind == "online", paced.c.gap + 0.0005 < paced.c.clip)
        .order_by(paced.c.pid, paced.c.index)
    )


def _seconds(session: Session, column: Any) -> Any:
    """A stored time as seconds since 1970, as the database works it out."""
    if session.get_bind().dialect.name == "sqlite":
        # SQLite keeps the UTC times as text, which julianday reads (1970 is day 2440587.5).
        return (func.julianday(column) - 2440587.5) * 86400.0
    return cast(func.extract("epoch", column), Float)
