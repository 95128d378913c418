"""Drives the participant's page in Chromium as a person would, on Playwright's fake clock.

The page animates with requestAnimationFrame and measures reaction times
with performance.now(); Playwright's clock stands in for both, so a test
watches a 3-second clip in milliseconds and knows the reaction time it
produced to within a frame.
"""

from __future__ import annotations

from pathlib import Path

from playwright.sync_api import Page, expect

from server.study.config import StudyConfig

CLIP_MS = 3_000  # a clip is 30 steps of 0.1 s
FRAME_MS = 16  # the fake clock's animation frames are 16 ms apart
OUTCOME_MS = 7_200  # the rest of the interaction, 70 steps
DEMO = StudyConfig(name="demo")
WAIT = 20_000


class ParticipantPage:
    def __init__(self, page: Page, base_url: str) -> None:
        self.page = page
        self.base_url = base_url

    @property
    def token(self) -> str:
        return self.page.url.rstrip("/").split("/")[-1]

    def open(self, study: str = "demo", query: str = "") -> None:
        self.page.clock.install(time=0)
        self.page.goto(f"{self.base_url}/s/{study}{query}")
        # Paused, page time moves only when the test says: run_for(ms) plays ms of it.
        self.page.clock.pause_at(60_000)
        self.button("I agree to take part").wait_for(timeout=WAIT)

    def button(self, name: str):  # type: ignore[no-untyped-def]
        return self.page.get_by_role("button", name=name)

    def shot(self, folder: Path, name: str) -> None:
        self.page.screenshot(path=str(folder / f"{name}.png"), full_page=True)

    def consent_and_read(self, keyboard: bool = False) -> None:
        if keyboard:
            self.button("I agree to take part").focus()
            self.page.keyboard.press("Enter")
            self.button("I have read the instructions").wait_for(timeout=WAIT)
            self.button("I have read the instructions").focus()
            self.page.keyboard.press("Enter")
        else:
            self.button("I agree to take part").click()
            self.button("I have read the instructions").click()

    def answer(self, option: str, keyboard: bool = False) -> None:
        radio = self.page.get_by_role("radio", name=option)
        if keyboard:
            radio.focus()
            self.page.keyboard.press("Space")
            self.page.keyboard.press("Enter")  # submits the form
        else:
            radio.check()
            self.button("Submit answer").click()

    def answer_questions(self, keyboard: bool = False) -> None:
        for q in DEMO.questions:
            expect(self.page.locator("#question-text")).to_have_text(q.text, timeout=WAIT)
            self.answer(q.answer, keyboard)

    def watch_clip(self, trial: int, of: int = DEMO.trials) -> None:
        """Wait for trial ``trial`` (from 1) to load, then let its clip play to the end."""
        expect(self.page.locator("#trial-progress")).to_have_text(
            f"Trial {trial} of {of}", timeout=WAIT
        )
        expect(self.page.locator("#trial-status")).to_have_text(
            "Watch the start of the interaction.", timeout=WAIT
        )
        # Up to the clip's end, then frame by frame: the choices appear within a frame of it.
        self.page.clock.run_for(CLIP_MS - 250)
        choices = self.page.locator("#choices")
        for _ in range(100):
            if choices.is_visible():
                break
            self.page.clock.run_for(FRAME_MS)
        expect(choices).to_be_visible(timeout=WAIT)

    def choose(self, choice: str, keyboard: bool = False, think_ms: int = 0) -> None:
        if think_ms:
            self.page.clock.run_for(think_ms)
        if keyboard:
            self.page.keyboard.press("y" if choice == "yield" else "p")
        else:
            self.page.locator(f"#choose-{choice}").click()
        expect(self.page.locator("#outcome")).to_be_visible(timeout=WAIT)

    def watch_outcome(self) -> None:
        self.page.clock.run_for(OUTCOME_MS)
        expect(self.button("Next")).to_be_enabled(timeout=WAIT)

    def next(self, keyboard: bool = False) -> None:
        if keyboard:
            self.page.keyboard.press("n")
        else:
            self.button("Next").click()

    def score(self) -> float:
        return float(self.page.locator("#score-value").inner_text())
