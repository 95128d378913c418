"""Every participant-facing string, from a study's ``texts`` block with English defaults.

The page, the study link's page and the pages of a study that takes no one
read their words from here, so a study can be run in another language by
translating this block (and its own consent, instructions, questions, survey
and debrief). ``{name}`` marks a value filled in where the text is shown.
"""

from __future__ import annotations

import re
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, StringConstraints

Line = Annotated[str, StringConstraints(max_length=1000)]
_PLACE = re.compile(r"\{(\w+)\}")  # a {name} place in a text, as texts.js reads it


# The two choices of a setting, as its buttons and the outcome say them.
ChoiceWords = Annotated[dict[Literal["yield", "pass"], Line], Field(min_length=2)]


class Texts(BaseModel):
    model_config = ConfigDict(extra="forbid")

    lang: str = Field(default="en", pattern=r"^[A-Za-z]{2,3}(-[A-Za-z0-9]{2,8})*$")
    loading: Line = "Loading…"
    error: Line = "Something went wrong: {message}"
    connection_lost: Line = "Connection lost. Retrying… your answer is kept."
    # The study link's page.
    starting: Line = "Starting the study…"
    needs_javascript: Line = (
        "This study needs JavaScript. Please turn it on and open the link again."
    )
    started_elsewhere_heading: Line = "This study was already started from another link"
    started_elsewhere_text: Line = (
        "Someone has already begun this study with your recruitment ID, from a different "
        "session link. If that was you, go back to the page you were taking part on: its "
        "address stays the same until you finish. Otherwise, please contact the researchers "
        "through the platform that sent you here."
    )
    start_failed_heading: Line = "The study could not start"
    start_failed_text: Line = "The connection failed. Check it, then try again."
    try_again: Line = "Try again"
    # A study that takes no one.
    draft_heading: Line = "This study is not open yet"
    draft_text: Line = (
        "This study has not opened yet and is not taking participants. Please try again "
        "later, or ask the researchers through the platform that sent you here."
    )
    paused_heading: Line = "This study is paused"
    paused_text: Line = (
        "This study is paused for now and is not taking participants. Please try again "
        "later, or ask the researchers through the platform that sent you here."
    )
    closed_heading: Line = "This study has closed"
    closed_text: Line = (
        "This study has closed and is not taking any more participants. Thank you for your "
        "interest."
    )
    full_heading: Line = "This study is full"
    full_text: Line = "This study is full: every place has been taken. Thank you for your interest."
    your_code: Line = "Your code:"
    back_to_recruiter: Line = "Go back to the recruiter"
    # The requirements check.
    check_heading: Line = "Checking your browser"
    check_status: Line = "Checking that your browser can show the study…"
    # A check that failed: what to change (each fix from the study's requirements; the
    # measured values are shown, never stored), then check again or leave.
    check_failed_heading: Line = "Your browser needs a change before you start"
    check_failed_text: Line = "To take part, please:"
    fix_window: Line = (
        "Make the window at least {min_width}\u00d7{min_height} pixels (it is "
        "{width}\u00d7{height} now): enlarge or maximise it, or zoom out with Ctrl and "
        "\u2212 (⌘ and \u2212 on a Mac)."
    )
    fix_pointer: Line = "Use a mouse or trackpad (this browser reports none)."
    fix_input: Line = "Use a keyboard, a mouse or a touch screen (this browser reports none)."
    fix_fps: Line = (
        "Use a smoother display: it showed {fps} frames a second and the study needs "
        "{min_fps}. Close other tabs and programs, or plug in a laptop, then check again."
    )
    window_now: Line = "Your window is now {width}\u00d7{height} pixels."
    check_again: Line = "Check again"
    check_leave: Line = "I can't, leave the study"
    # What the study needs, as the unsupported exit says it (no measured values).
    need_window: Line = "a window at least {min_width}\u00d7{min_height} pixels"
    need_pointer: Line = "a mouse or trackpad"
    need_input: Line = "a keyboard, a mouse or a touch screen"
    need_fps: Line = "a display that shows at least {min_fps} frames a second"
    # Consent, instructions, questions.
    consent_heading: Line = "Consent"
    agree: Line = "I agree to take part"
    decline: Line = "I do not agree"
    instructions_heading: Line = "Instructions"
    your_car_long: Line = "your car, labelled “You”"
    robot_car_long: Line = "the autonomous car"
    instructions_keys: Line = (
        "In each trial, press Y or P (or click) to choose what your car does, and N to go "
        "on to the next trial. R replays the clip."
    )
    instructions_done: Line = "I have read the instructions"
    still_label: Line = (
        "Still picture of the {setting} setting: your blue car labelled You and the orange "
        "autonomous car"
    )
    still_caption: Line = "{setting}: you drive the blue car; the orange car is autonomous."
    question_heading: Line = "Before you start"
    submit_answer: Line = "Submit answer"
    tries_left_one: Line = "({n} try left)"
    tries_left_many: Line = "({n} tries left)"
    # Trials.
    score: Line = "Score:"
    trial_progress: Line = "Trial {n} of {of}"
    clip_label: Line = (
        "Animation of the {setting} interaction: your blue car labelled You and the orange "
        "autonomous car"
    )
    you: Line = "You"
    robot_car: Line = "Autonomous car"
    choices_group: Line = "What does your car do?"
    watch: Line = "Watch the start of the interaction."
    choose_now: Line = "What does your car do now?"
    saving: Line = "Saving your choice…"
    you_chose: Line = "You chose:"
    this_trial: Line = "This trial:"
    points: Line = "points"
    happened: Line = "Here is what happened."
    press_next: Line = "Press Next to continue."
    next: Line = "Next"
    replay: Line = "Replay the clip"
    collided: Line = "The cars collided."
    you_first: Line = "You went first."
    robot_first: Line = "The autonomous car went first."
    attention_note: Line = "Attention check: for this clip, choose “{choice}”."
    attention_right: Line = "Attention check: you chose as asked. It does not change your score."
    attention_wrong: Line = (
        "Attention check: that was not the choice asked for. It does not change your score."
    )
    # Survey.
    survey_heading: Line = "A few questions about the study"
    survey_intro: Line = "There are no right or wrong answers."
    survey_submit: Line = "Submit answers"
    # Endings.
    completed_heading: Line = "Thank you"
    screened_out_heading: Line = "Thank you for your interest"
    screened_out_text: Line = (
        "Your answers to the questions mean you cannot take part in this study."
    )
    declined_heading: Line = "You chose not to take part"
    declined_text: Line = "Nothing more is recorded. You can close this page."
    full_after_questions: Line = (
        "Every place in this study was taken while you were answering. Thank you for your interest."
    )
    unsupported_heading: Line = "Your browser cannot show this study"
    unsupported_text: Line = (
        "This study needs {shortfalls}, which this browser could not offer. Thank you for "
        "your interest."
    )
    redirecting: Line = "Taking you back in a moment…"
    continue_now: Line = "Continue now"
    car_label: Line = "You"  # drawn on the participant's car
    # In person: live drives (and walks across the drone's room).
    drive_heading: Line = "Drive {n} of {of}"
    crossing_heading: Line = "Crossing {n} of {of}"
    practice_drive_heading: Line = "Practice drive {n} of up to {runs}"
    practice_crossing_heading: Line = "Practice crossing {n} of up to {runs}"
    drive_help: Line = (
        "Arrow keys or WASD: ↑ accelerate, ↓ brake, ← → steer. A wheel or gamepad works too."
    )
    walk_help: Line = (
        "Arrow keys or WASD move you across the room (or the lab's tracker does). The orange "
        "disc is the drone."
    )
    practice_status: Line = "Practise without the autonomous car: score {points} points to begin."
    ready_status: Line = "Press Start when you are ready."
    drone: Line = "Drone"
    road_label: Line = "Live view: you in blue, labelled You, and the robot in orange"
    start_driving: Line = "Start driving"
    start_crossing: Line = "Start crossing"
    start_next_drive: Line = "Start the next drive"
    start_next_crossing: Line = "Start the next crossing"
    practice_go: Line = "Practice: drive!"
    go: Line = "Drive!"
    practice_done: Line = "Practice done. The drives with the autonomous car come next."
    practice_again: Line = "Not quite: {points} points. Practise once more."
    stored_next: Line = "Stored. Press Start for the next drive."
    speed: Line = "Speed:"
    metres_per_second: Line = "m/s"
    this_drive: Line = "This drive:"
    setup_wheel: Line = "Set up a wheel or gamepad"
    keyboard: Line = "Keyboard"
    using_device: Line = "Using {device}"
    setup_heading: Line = "Wheel or gamepad"
    setup_press: Line = "Press any button on the device so the browser shows it."
    setup_device: Line = "Device: {device}"
    setup_no_device: Line = "No device yet: press a button on it, then open this again."
    setup_axes: Line = "Axes now: {axes}"
    axis_none: Line = "none"
    axis_n: Line = "axis {n}"
    steering_axis: Line = "Steering axis"
    invert_steering: Line = "Invert steering"
    throttle_axis: Line = "Throttle axis"
    invert_throttle: Line = "Invert throttle"
    brake_axis: Line = "Brake axis"
    invert_brake: Line = "Invert brake"
    pedal_range: Line = "Pedal range"
    pedal_full: Line = "\u22121 to 1 (rest at one end)"
    pedal_half: Line = "0 to 1"
    dead_zone: Line = "Dead zone"
    save_device: Line = "Save for this device"
    cancel: Line = "Cancel"
    # The settings' names and choices, where the study words them otherwise.
    setting_titles: dict[Annotated[str, StringConstraints(max_length=50)], Line] = Field(
        default_factory=dict, max_length=20
    )
    choices: dict[Annotated[str, StringConstraints(max_length=50)], ChoiceWords] = Field(
        default_factory=dict, max_length=20
    )

    def fill(self, key: str, **values: object) -> str:
        """Text ``key`` with its ``{name}`` places filled from ``values``, as the page's
        ``format`` does: a place with no value, or a stray brace, is left as written (a
        study's translation must not turn a page into a server error)."""
        return _PLACE.sub(
            lambda m: str(values[m[1]]) if m[1] in values else m[0], getattr(self, key)
        )

    def title(self, setting: str, default: str) -> str:
        return self.setting_titles.get(setting, default)

    def choice_words(self, setting: str, default: dict[str, str]) -> dict[str, str]:
        return dict(self.choices.get(setting, default))
