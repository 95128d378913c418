"""Trial data as one tidy long data frame (the columns of the long export and its codebook)."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import pandas as pd

from server.store.db import make_engine, reader_factory
from server.store.exports import LONG, stream, unguard

TYPES = {"integer": "Int64", "number": "float64", "string": "string"}
# Columns the long export gained later: an older export without them still loads.
LATER = {
    "study_id", "session_id", "frame_median_ms", "frame_p95_ms", "frame_max_ms",
    "dropped_frames", "hidden_ms", "blur_events", "replays", "viewport_w", "viewport_h",
    "device_pixel_ratio", "attention", "attention_correct", "status",
}  # fmt: skip


def _analysed(frame: pd.DataFrame, attention: bool) -> pd.DataFrame:
    """Attention checks are not part of the analysis unless asked for."""
    if attention:
        return frame
    return frame[frame["attention"].fillna(0) == 0].reset_index(drop=True)


def _typed(frame: pd.DataFrame) -> pd.DataFrame:
    for column, kind, _ in LONG:
        if kind == "datetime":
            frame[column] = pd.to_datetime(frame[column], format="ISO8601")
        elif kind == "string":  # the CSV guards text against spreadsheet formulas
            frame[column] = frame[column].map(unguard, na_action="ignore").astype("string")
        else:
            frame[column] = frame[column].astype(TYPES[kind])
    return frame


def from_csv(path: str | Path, attention: bool = False) -> pd.DataFrame:
    """Read a long export (``influence export --table long``) with the codebook's types.

    Attention-check trials are left out unless ``attention``.
    """
    frame = pd.read_csv(path, dtype=str, keep_default_na=False, na_values=[""])
    missing = [c for c, _, _ in LONG if c not in frame.columns and c not in LATER]
    if missing:
        raise ValueError(f"{path} is not a long export: no column(s) {', '.join(missing)}")
    for column in LATER - set(frame.columns):
        frame[column] = pd.NA
    return _analysed(_typed(frame[[c for c, _, _ in LONG]]), attention)


def trials(db_url: str, study: str, attention: bool = False) -> pd.DataFrame:
    """Every (non-preview) trial of ``study`` in the database at ``db_url`` (attention
    checks only if ``attention``)."""
    engine = make_engine(db_url)
    try:
        with reader_factory(engine)() as session:
            text = "".join(stream(session, study, "long", "csv"))
    finally:
        engine.dispose()
    frame = pd.read_csv(
        io.StringIO(text),
        dtype=str,
        keep_default_na=False,
        na_values=[""],
        quoting=csv.QUOTE_MINIMAL,
    )
    return _analysed(_typed(frame), attention)
