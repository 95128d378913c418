"""What the paper reports, as data: every claim `influence reproduce` re-runs.

Each claim is one sentence of the paper with the test behind it, the
statistic it prints, the sample it had and the direction it found. Nothing
here is computed; ``analysis.claims`` computes ours with the same test and
sets the two side by side. ``None`` marks what the paper does not print
(e.g. the highway's Z). The section numbers are those of
``long-term-influence.tex``: 4 (``sec:user1``), 5 (``sec:sims``), 6 (``sec:user2``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Test = Literal["wilcoxon", "paired_t", "rm_anova", "holm_t"]
Experiment = Literal["online", "inperson", "grid", "drone"]


@dataclass(frozen=True)
class Claim:
    id: str
    section: str
    experiment: Experiment
    statement: str  # the paper's words, shortened
    test: Test
    measure: str  # the column tested
    statistic: float | None  # as printed (Z for Wilcoxon, t, F)
    df: int | None
    p: str  # as printed: "< .001", "= .248", "< .05"
    significant: bool  # at .05, as the paper reads it
    n: int | None  # the pairs (or subjects) behind the statistic
    # "higher:last" = the measure is higher at the last interaction(s) than the first;
    # "higher:<robot>" = higher with that robot; None where the paper gives no direction.
    direction: str | None
    setting: str | None = None  # the driving setting, "all" for pooled


def _online(setting: str, statement: str, z: float | None, p: str, sig: bool, d: str | None):
    # The pooled test has a pair per participant and setting: its Z = -5.798 is exactly 49
    # rising and 6 falling of 3 x 45 = 135 pairs (each change +-1, ties dropped).
    n = 135 if setting == "all" else 45
    return Claim(f"online-{setting}", "4", "online", statement, "wilcoxon", "passed", z, None,
                 p, sig, n, d, setting)  # fmt: skip


def _inperson(setting: str, statement: str, t: float, df: int, p: str) -> Claim:
    return Claim(f"inperson-{setting}", "4", "inperson", statement, "paired_t",
                 "lane_progress_m", t, df, p, True, df + 1, "higher:last", setting)  # fmt: skip


CLAIMS: tuple[Claim, ...] = (
    _online(
        "all",
        "Online users passed the autonomous car more often by the end of the experiment, "
        "averaged across the three settings (Wilcoxon, first vs final interaction).",
        -5.798,
        "< .001",
        True,
        "higher:last",
    ),
    _online(
        "highway",
        "The change in passing was statistically significant for the highway.",
        None,
        "< .05",
        True,
        "higher:last",
    ),
    _online(
        "intersection",
        "The change in passing was statistically significant for the intersection.",
        None,
        "< .05",
        True,
        "higher:last",
    ),
    _online(
        "roundabout",
        "The change was not significant for the roundabout, where humans rarely yielded.",
        -1.155,
        "= .248",
        False,
        None,
    ),
    _inperson(
        "all",
        "In-person drivers' lane progress was significantly higher at the final "
        "interaction than the first (paired t, the three settings' pairs pooled).",
        -5.952,
        29,
        "< .001",
    ),
    _inperson("highway", "The same on the highway.", -2.4, 9, "< .05"),
    _inperson("intersection", "The same at the intersection.", -3.1, 9, "< .05"),
    _inperson("roundabout", "The same at the roundabout.", -5.6, 9, "< .001"),
    Claim(
        "grid-anova",
        "5",
        "grid",
        "The robot's controller had a significant main effect on lane progress "
        "(repeated-measures ANOVA, 100 interactions per robot x human pair).",
        "rm_anova",
        "lane_progress_m",
        None,
        None,
        "< .05",
        True,
        100,
        None,
        "highway",
    ),
    Claim(
        "grid-be-vs-stackelberg",
        "5",
        "grid",
        "For each type of simulated human, Belief Entropy gave significantly lower lane "
        "progress than Stackelberg (post hoc).",
        "holm_t",
        "lane_progress_m",
        None,
        None,
        "< .05",
        True,
        100,
        "higher:stackelberg",
        "highway",
    ),
    Claim(
        "grid-be-vs-noise",
        "5",
        "grid",
        "For each type of simulated human, Belief Entropy gave significantly lower lane "
        "progress than Noise (post hoc).",
        "holm_t",
        "lane_progress_m",
        None,
        None,
        "< .05",
        True,
        100,
        "higher:noise",
        "highway",
    ),
    Claim(
        "drone-reverse",
        "6",
        "drone",
        "The Stackelberg drone spent significantly more time backing up than Belief "
        "Entropy (paired t, matched by interaction).",
        "paired_t",
        "robot_reversed_s",
        13.02,
        327,
        "< .001",
        True,
        328,
        "higher:stackelberg",
        "drone",
    ),
    Claim(
        "drone-first-last",
        "6",
        "drone",
        "With the Stackelberg drone, the final 8 interactions had a higher average reverse "
        "time than the first 8, not significantly (paired t per participant).",
        "paired_t",
        "robot_reversed_s",
        -1.45,
        10,
        "= .09",
        False,
        11,
        "higher:last",
        "drone",
    ),
)
