"""Every participant-facing word comes from the study's texts block: a study translated
into German, taken in real Chromium, shows no English word of the defaults anywhere."""

from __future__ import annotations

import re

import httpx
from playwright.sync_api import expect
from sqlalchemy import select

from server.store.db import make_engine, reader_factory, session_factory, transaction
from server.store.models import Trial
from server.study.config import StudyConfig
from server.study.texts import Texts
from tests.participant_page import CLIP_MS, FRAME_MS, OUTCOME_MS, WAIT
from tests.studies import create_open_study

GERMAN = {
    "lang": "de",
    "loading": "Wird geladen …",
    "error": "Etwas ist schiefgegangen: {message}",
    "connection_lost": "Verbindung unterbrochen. Neuer Versuch … Ihre Antwort bleibt erhalten.",
    "starting": "Die Studie startet …",
    "needs_javascript": "Diese Studie braucht JavaScript.",
    "started_elsewhere_heading": "Diese Studie wurde schon über einen anderen Link begonnen",
    "started_elsewhere_text": "Gehen Sie zurück zu der Seite, auf der Sie teilgenommen haben.",
    "start_failed_heading": "Die Studie konnte nicht starten",
    "start_failed_text": "Die Verbindung ist fehlgeschlagen.",
    "try_again": "Noch einmal versuchen",
    "paused_heading": "Diese Studie ist pausiert",
    "paused_text": "Bitte versuchen Sie es später noch einmal.",
    "closed_heading": "Diese Studie ist beendet",
    "closed_text": "Diese Studie nimmt keine Teilnehmenden mehr auf.",
    "full_heading": "Diese Studie ist voll",
    "full_text": "Alle Plätze sind vergeben.",
    "your_code": "Ihr Code:",
    "back_to_recruiter": "Zurück zur Plattform",
    "check_heading": "Ihr Browser wird geprüft",
    "check_status": "Wir prüfen, ob Ihr Browser die Studie zeigen kann …",
    "consent_heading": "Einwilligung",
    "agree": "Ich willige ein",
    "decline": "Ich willige nicht ein",
    "instructions_heading": "Anleitung",
    "your_car_long": "Ihr Auto, beschriftet mit „You“",
    "robot_car_long": "das autonome Auto",
    "instructions_keys": "Drücken Sie Y oder P (oder klicken Sie), N: weiter, R: wiederholen.",
    "instructions_done": "Ich habe die Anleitung gelesen",
    "still_label": "Standbild: {setting}",
    "still_caption": "{setting}: Sie fahren das blaue Auto; das orange ist autonom.",
    "question_heading": "Bevor Sie beginnen",
    "submit_answer": "Antwort senden",
    "tries_left_one": "(noch {n} Versuch)",
    "tries_left_many": "(noch {n} Versuche)",
    "score": "Punktestand:",
    "trial_progress": "Durchgang {n} von {of}",
    "clip_label": "Animation: {setting}",
    "you": "Sie",
    "robot_car": "Autonomes Auto",
    "choices_group": "Was macht Ihr Auto?",
    "watch": "Sehen Sie sich den Beginn der Begegnung an.",
    "choose_now": "Was macht Ihr Auto jetzt?",
    "saving": "Ihre Wahl wird gespeichert …",
    "you_chose": "Ihre Wahl:",
    "this_trial": "Dieser Durchgang:",
    "points": "Punkte",
    "happened": "Das ist passiert.",
    "press_next": "Drücken Sie Weiter.",
    "next": "Weiter",
    "replay": "Clip wiederholen",
    "collided": "Die Autos sind zusammengestoßen.",
    "you_first": "Sie waren zuerst.",
    "robot_first": "Das autonome Auto war zuerst.",
    "attention_note": "Aufmerksamkeitstest: Wählen Sie bei diesem Clip „{choice}“.",
    "attention_right": "Aufmerksamkeitstest: richtig gewählt.",
    "attention_wrong": "Aufmerksamkeitstest: nicht die verlangte Wahl.",
    "survey_heading": "Ein paar Fragen zur Studie",
    "survey_intro": "Es gibt keine richtigen oder falschen Antworten.",
    "survey_submit": "Antworten senden",
    "completed_heading": "Vielen Dank",
    "screened_out_heading": "Danke für Ihr Interesse",
    "screened_out_text": "Sie können an dieser Studie leider nicht teilnehmen.",
    "declined_heading": "Sie haben sich gegen die Teilnahme entschieden",
    "declined_text": "Es wird nichts weiter gespeichert.",
    "full_after_questions": "Alle Plätze wurden vergeben, während Sie antworteten.",
    "unsupported_heading": "Ihr Browser kann diese Studie nicht zeigen",
    "unsupported_text": "Es fehlt: {shortfalls}.",
    "redirecting": "Sie werden gleich weitergeleitet …",
    "continue_now": "Jetzt weiter",
    "car_label": "Sie",
    "setting_titles": {"highway": "Autobahn"},
    "choices": {
        "highway": {"yield": "Bremsen und hinten bleiben", "pass": "Überholen"},
    },
}
STUDY = StudyConfig(
    name="deutsch",
    title="Fahren mit einem autonomen Auto",
    settings=["highway"],
    trials_per_setting=1,
    consent="Sie sind eingeladen, an einer Studie teilzunehmen.",
    instructions="Sie fahren das blaue Auto.",
    questions=[
        {
            "id": "auto",
            "text": "Welches Auto steuern Sie?",
            "options": ["Das Auto mit „You“", "Das autonome Auto"],
            "answer": "Das Auto mit „You“",
            "feedback": "Das stimmt nicht.",
        },
    ],
    attention_checks={"count": 1, "positions": [1], "answer": "pass"},
    survey=[
        {
            "id": "vertrauen",
            "kind": "likert",
            "text": "Ich habe dem Auto vertraut.",
            "scale": ["Gar nicht", "Etwas", "Sehr"],
        }
    ],
    debrief="Danke für Ihre Teilnahme.",
    completed={"code": "FERTIG"},
    texts=GERMAN,
)
# Each English default's longest stretch without a {place}, and the English setting's words.
ENGLISH = sorted(
    {
        max(re.split(r"\{\w+\}", v), key=len).strip(" ()")
        for k, v in Texts().model_dump().items()
        if isinstance(v, str) and k != "lang"
    }
    | {"Highway", "Slow down and stay behind the autonomous car", "Trial"}
)


def _no_english(page) -> None:  # type: ignore[no-untyped-def]
    body = page.locator("body").inner_text()
    left = [e for e in ENGLISH if len(e) > 3 and e in body]
    assert left == [], f"English words on the page: {left}\n---\n{body}"
    assert page.evaluate("document.documentElement.lang") == "de"


def _play_clip(page) -> None:  # type: ignore[no-untyped-def]
    page.clock.run_for(CLIP_MS - 250)
    for _ in range(100):
        if page.locator("#choices").is_visible():
            break
        page.clock.run_for(FRAME_MS)
    expect(page.locator("#choices")).to_be_visible()


def test_a_study_translated_into_german_shows_only_german_words(site, new_page, shots):
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, STUDY)
    page = new_page(width=1100, height=900)
    page.clock.install(time=0)
    page.goto(f"{site.url}/s/deutsch?PROLIFIC_PID=de1")
    page.clock.pause_at(60_000)
    button = page.get_by_role("button", name="Ich willige ein", exact=True)
    button.wait_for(timeout=WAIT)
    expect(page.get_by_role("heading", name="Einwilligung")).to_be_visible()
    _no_english(page)
    page.screenshot(path=str(shots / "1-einwilligung.png"), full_page=True)
    button.click()
    expect(page.get_by_role("heading", name="Anleitung")).to_be_visible()
    expect(page.get_by_role("figure").first).to_contain_text("Autobahn: Sie fahren")
    _no_english(page)
    page.get_by_role("button", name="Ich habe die Anleitung gelesen").click()
    page.get_by_role("radio", name="Das autonome Auto").check()
    page.get_by_role("button", name="Antwort senden").click()
    expect(page.locator("#question-feedback")).to_have_text("Das stimmt nicht. (noch 1 Versuch)")
    _no_english(page)
    page.get_by_role("radio", name="Das Auto mit „You“").check()
    page.get_by_role("button", name="Antwort senden").click()

    expect(page.locator("#trial-progress")).to_have_text("Durchgang 1 von 2", timeout=WAIT)
    expect(page.locator("#trial-status")).to_have_text(
        "Sehen Sie sich den Beginn der Begegnung an."
    )
    expect(page.locator("#trial-setting")).to_have_text("Autobahn")
    _play_clip(page)
    group = page.get_by_role("group", name="Was macht Ihr Auto?")
    expect(group.get_by_role("button", name="Überholen")).to_be_visible()
    expect(page.get_by_role("button", name="Clip wiederholen")).to_be_enabled()
    _no_english(page)
    page.screenshot(path=str(shots / "2-wahl.png"), full_page=True)
    group.get_by_role("button", name="Überholen").click()
    expect(page.locator("#outcome")).to_contain_text("Ihre Wahl: Überholen", timeout=WAIT)
    page.clock.run_for(OUTCOME_MS)
    expect(page.get_by_role("button", name="Weiter")).to_be_enabled(timeout=WAIT)
    _no_english(page)
    page.screenshot(path=str(shots / "3-ergebnis.png"), full_page=True)
    page.get_by_role("button", name="Weiter").click()

    expect(page.locator("#attention-note")).to_have_text(
        "Aufmerksamkeitstest: Wählen Sie bei diesem Clip „Überholen“.", timeout=WAIT
    )
    _play_clip(page)
    page.keyboard.press("p")
    expect(page.locator("#outcome-note")).to_have_text("Aufmerksamkeitstest: richtig gewählt.")
    page.clock.run_for(OUTCOME_MS)
    expect(page.get_by_role("button", name="Weiter")).to_be_enabled(timeout=WAIT)
    _no_english(page)
    page.keyboard.press("n")

    expect(page.get_by_role("heading", name="Ein paar Fragen zur Studie")).to_be_visible(
        timeout=WAIT
    )
    page.get_by_role("group", name="Ich habe dem Auto vertraut.").get_by_label("Etwas").check()
    _no_english(page)
    page.get_by_role("button", name="Antworten senden").click()
    expect(page.get_by_role("heading", name="Vielen Dank")).to_be_visible(timeout=WAIT)
    expect(page.locator("#done-code-value")).to_have_text("FERTIG")
    _no_english(page)
    page.screenshot(path=str(shots / "4-danke.png"), full_page=True)
    with reader_factory(engine)() as s:
        assert [t.choice for t in s.scalars(select(Trial).order_by(Trial.index))] == [
            "pass",
            "pass",
        ]
    engine.dispose()


def test_a_full_german_study_says_so_in_german_at_its_link(site, new_page, shots):
    engine = make_engine(site.db_url)
    with transaction(session_factory(engine)) as s:
        create_open_study(s, STUDY.model_copy(update={"name": "voll", "target_per_condition": 1}))
    engine.dispose()
    first = new_page()
    first.goto(f"{site.url}/s/voll")
    expect(first.get_by_role("heading", name="Einwilligung")).to_be_visible(timeout=WAIT)
    token = first.url.rsplit("/", 1)[-1]
    with httpx.Client(base_url=site.url) as http:
        http.post(f"/api/p/{token}/consent", json={"request_id": "einwilligung", "agree": True})
        http.post(f"/api/p/{token}/instructions", json={"request_id": "anleitung-1"})
        r = http.post(
            f"/api/p/{token}/answer",
            json={"request_id": "antwort-1", "question": "auto", "answer": "Das Auto mit „You“"},
        )
        assert r.json()["state"]["status"] == "in-progress"
    late = new_page()
    late.goto(f"{site.url}/s/voll")
    expect(late.get_by_role("heading", name="Diese Studie ist voll")).to_be_visible()
    expect(late.locator("#unavailable-text")).to_have_text("Alle Plätze sind vergeben.")
    assert late.evaluate("document.documentElement.lang") == "de"
    late.screenshot(path=str(shots / "voll.png"), full_page=True)
