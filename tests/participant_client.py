"""A participant driving the study over HTTP, as the browser does (for the tests)."""

from __future__ import annotations

import uuid
from typing import Any

import httpx


def rid() -> str:
    return uuid.uuid4().hex


class Walker:
    def __init__(self, http: httpx.Client, study: str, **params: str) -> None:
        self.http = http
        r = http.post(f"/api/studies/{study}/start", json={"params": params})
        r.raise_for_status()
        self.state: dict[str, Any] = r.json()
        self.token: str = self.state["token"]
        self.outcomes: list[dict[str, Any]] = []

    def post(self, path: str, body: dict[str, Any]) -> httpx.Response:
        return self.http.post(f"/api/p/{self.token}/{path}", json=body)

    def refresh(self) -> dict[str, Any]:
        r = self.http.get(f"/api/p/{self.token}")
        r.raise_for_status()
        self.state = r.json()
        return self.state

    @property
    def step(self) -> dict[str, Any]:
        return self.state["step"]

    def consent(self) -> None:
        r = self.post("consent", {"request_id": rid(), "agree": True})
        r.raise_for_status()
        self.state = r.json()

    def instructions(self) -> None:
        r = self.post("instructions", {"request_id": rid()})
        r.raise_for_status()
        self.state = r.json()

    def answer(self, correct: bool = True) -> bool:
        content = self.state["content"]
        options = content["options"]
        # The demo's right answers are the first option of each question.
        given = options[0] if correct else options[-1]
        r = self.post("answer", {"request_id": rid(), "question": content["id"], "answer": given})
        r.raise_for_status()
        self.state = r.json()["state"]
        return r.json()["correct"]

    def qualify(self) -> None:
        self.consent()
        self.instructions()
        while self.step["kind"] == "question":
            self.answer()

    def trial(self, choice: str = "pass", request_id: str | None = None) -> dict[str, Any]:
        clip = self.http.get(f"/api/p/{self.token}/trial")
        clip.raise_for_status()
        k = clip.json()["trial"]
        body = {"request_id": request_id or rid(), "trial": k, "choice": choice, "reaction_ms": 850}
        r = self.post("choice", body)
        r.raise_for_status()
        out = r.json()
        self.outcomes.append(out)
        nxt = self.post("next", {"request_id": rid()})
        nxt.raise_for_status()
        self.state = nxt.json()
        return out

    def finish(self, choice: str = "pass") -> None:
        while self.step["kind"] == "trial":
            self.trial(choice)
