"""The paper's statistics, with the numbers a paper prints.

Every result is a frozen dataclass whose fields are named as scipy names
them (``statistic``, ``pvalue``, ``df`` where there is one), with the extra
numbers a paper prints beside them. numpy and scipy only; the tests check each function against
scipy, statsmodels and pingouin (test-only oracles) and published values.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from scipy import stats as sps

# Up to this many non-zero pairs (or observations in all, for Mann-Whitney) ``method="auto"``
# gives the exact p: scipy's own cutoff for its exact signed-rank test. scipy falls back to
# the normal approximation for tied data above 13 pairs, because it enumerates every sign
# pattern; counting over rank sums (below) costs nothing at 50 even with ties, and ties are
# the rule here (a first-vs-last change of a yield/pass choice is -1, 0 or +1).
EXACT_MAX = 50
# The small-sample warnings: a rank test on fewer than this many non-zero pairs (per group,
# for Mann-Whitney) and a t or F test on fewer error degrees of freedom than SMALL_DF. With
# fewer than 6 pairs a two-sided signed-rank test cannot reach p < .05 at all (its smallest
# exact p with 5 pairs is 2 / 2**5 = .0625).
SMALL_N = 6
SMALL_DF = 5
Method = Literal["auto", "exact", "approx"]


@dataclass(frozen=True)
class Wilcoxon:
    """Paired Wilcoxon signed-rank test: the exact p where asked (or small, with ``"auto"``)
    and always the normal approximation's Z and p (as SPSS reports them)."""

    statistic: float  # the smaller of the two rank sums
    z: float  # from the smaller rank sum, so <= 0
    pvalue: float  # two-sided, by ``method``
    n: int  # pairs with a non-zero difference
    n_zero: int
    rank_sum_pos: float
    rank_sum_neg: float
    direction: Literal["x<y", "x>y", "none"]
    r: float  # effect size |z| / sqrt(n)
    pvalue_asymptotic: float = float("nan")  # the normal approximation's two-sided p
    method: Literal["exact", "asymptotic"] = "asymptotic"  # how ``pvalue`` was computed


@dataclass(frozen=True)
class PairedT:
    statistic: float  # t
    df: int
    pvalue: float
    mean_diff: float
    ci95: tuple[float, float]
    dz: float  # mean difference / SD of the differences


@dataclass(frozen=True)
class RMAnova:
    """One-way repeated-measures ANOVA with sphericity diagnostics."""

    statistic: float  # F
    df1: int
    df2: int
    pvalue: float
    partial_eta_sq: float
    gg_epsilon: float
    pvalue_gg: float
    hf_epsilon: float
    pvalue_hf: float
    mauchly_w: float
    mauchly_pvalue: float
    n: int  # subjects used
    dropped: tuple[str, ...] = ()  # subjects left out for missing cells (drop_incomplete=True)


@dataclass(frozen=True)
class Trend:
    """Least-squares line of y on x, and the t test of a zero slope (df = n - 2)."""

    slope: float
    intercept: float
    rvalue: float
    pvalue: float
    n: int


@dataclass(frozen=True)
class MannWhitney:
    """Mann-Whitney U of two independent groups: exact p where small, and the normal
    approximation's tie-corrected Z (no continuity correction, as SPSS prints it)."""

    statistic: float  # U of x: rank sum of x - n_x (n_x + 1) / 2
    z: float  # from the smaller U, so <= 0
    pvalue: float  # two-sided, by ``method``
    pvalue_asymptotic: float
    method: Literal["exact", "asymptotic"]
    n_x: int
    n_y: int
    mean_rank_x: float
    mean_rank_y: float
    r: float  # effect size |z| / sqrt(n_x + n_y)


@dataclass(frozen=True)
class WelchT:
    """Welch's t-test of two independent groups (no equal-variance assumption)."""

    statistic: float  # t of x - y
    df: float  # Welch-Satterthwaite
    pvalue: float
    mean_diff: float
    ci95: tuple[float, float]
    d: float  # Cohen's d: the difference over the pooled SD
    n_x: int
    n_y: int


@dataclass(frozen=True)
class MixedEffect:
    """One row of a mixed ANOVA: the between factor, the within factor or their interaction."""

    source: str
    statistic: float  # F
    df1: int
    df2: int
    pvalue: float
    partial_eta_sq: float
    gg_epsilon: float | None  # within and interaction rows (None for the between factor)
    pvalue_gg: float | None


@dataclass(frozen=True)
class MixedAnova:
    """Two-way mixed ANOVA: one between-subject factor, one within-subject factor."""

    effects: tuple[MixedEffect, ...]  # between, within, interaction
    n: int  # subjects used
    groups: dict[str, int]  # subjects per level of the between factor
    levels: int  # levels of the within factor
    dropped: tuple[str, ...] = ()  # subjects left out for missing cells


@dataclass(frozen=True)
class Comparison:
    a: str
    b: str
    statistic: float
    pvalue: float
    pvalue_adj: float


def _paired(x: object, y: object) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim != 1:
        raise ValueError("x and y must be 1-D and of the same length (one pair per subject)")
    if np.isnan(x).any() or np.isnan(y).any():
        raise ValueError("x and y must not contain missing values")
    return x, y


def _doubled(ranks: np.ndarray) -> np.ndarray:
    """Mid-ranks (multiples of 1/2) as exact integers: twice the rank."""
    return np.rint(2 * ranks).astype(np.int64)


def signed_rank_exact(ranks: object, statistic: float) -> float:
    """Two-sided exact p of a signed-rank statistic: P(T <= t) doubled, capped at 1.

    ``ranks``: the non-zero differences' ranks, shape (n,), mid-ranks where they tie;
    ``statistic``: the smaller of the two rank sums. Under the null each difference's sign
    is + or - with probability 1/2 whatever its rank, so T's distribution is counted over
    the sums of every subset of ``ranks`` (in half-rank units, exactly). Without ties this
    is scipy's ``method="exact"``; with ties it is the exact conditional (permutation)
    distribution that scipy's ``PermutationMethod`` enumerates sign pattern by sign pattern.
    """
    a = _doubled(np.asarray(ranks, dtype=float))
    counts = np.zeros(int(a.sum()) + 1)
    counts[0] = 1.0
    for step in a:  # P(sum = s) after each sign: half stays, half moves up by the rank
        moved = np.zeros_like(counts)
        moved[step:] = counts[: len(counts) - step]
        counts = 0.5 * (counts + moved)
    t = int(np.rint(2 * statistic))
    return float(min(1.0, 2.0 * counts[: t + 1].sum()))


def wilcoxon(
    x: object,
    y: object,
    zero_method: Literal["wilcox", "pratt"] = "wilcox",
    correction: bool = False,
    method: Method = "approx",
) -> Wilcoxon:
    """Paired signed-rank test of x against y.

    ``zero_method="wilcox"`` drops zero differences (SPSS); ``"pratt"`` ranks
    them and then leaves their ranks out of both sums. The variance carries
    the tie correction; ``correction`` applies a 0.5 continuity correction.
    ``method``: ``"approx"`` (the default, SPSS's asymptotic p), ``"exact"`` (the exact
    distribution given the ranks, ties and all: ``signed_rank_exact``) or ``"auto"``
    (exact up to ``EXACT_MAX`` non-zero pairs). Z and ``pvalue_asymptotic`` are always
    the normal approximation's.
    """
    x, y = _paired(x, y)
    d = x - y
    n_zero = int((d == 0).sum())
    if zero_method == "wilcox":
        d = d[d != 0]
    ranks = sps.rankdata(np.abs(d))
    pos, neg = float(ranks[d > 0].sum()), float(ranks[d < 0].sum())
    n = int((d != 0).sum())
    if n == 0:
        raise ValueError("every difference is zero: the test is undefined")
    m = len(d)
    mean = m * (m + 1) / 4.0
    var = m * (m + 1) * (2 * m + 1) / 24.0
    if zero_method == "pratt" and n_zero:
        mean -= n_zero * (n_zero + 1) / 4.0
        var -= n_zero * (n_zero + 1) * (2 * n_zero + 1) / 24.0
    _, counts = np.unique(np.abs(d)[d != 0], return_counts=True)
    var -= (counts**3 - counts).sum() / 48.0
    statistic = min(pos, neg)
    shift = statistic - mean
    if correction:
        shift = min(shift + 0.5, 0.0)
    z = shift / np.sqrt(var) if var > 0 else 0.0
    direction = "x<y" if neg > pos else "x>y" if pos > neg else "none"
    asymptotic = float(2 * sps.norm.cdf(z))
    if method not in ("auto", "exact", "approx"):
        raise ValueError("method must be 'auto', 'exact' or 'approx'")
    exact = method == "exact" or (method == "auto" and n <= EXACT_MAX)
    p = signed_rank_exact(ranks[d != 0], statistic) if exact else asymptotic
    return Wilcoxon(
        statistic,
        float(z),
        p,
        n,
        n_zero,
        pos,
        neg,
        direction,
        float(abs(z) / np.sqrt(n)),
        asymptotic,
        "exact" if exact else "asymptotic",
    )


def _independent(x: object, y: object) -> tuple[np.ndarray, np.ndarray]:
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.ndim != 1 or y.ndim != 1:
        raise ValueError("x and y must be 1-D (one value per subject)")
    if np.isnan(x).any() or np.isnan(y).any():
        raise ValueError("x and y must not contain missing values")
    return x, y


def rank_sum_exact(ranks: object, n_x: int, statistic: float) -> float:
    """Two-sided exact p of a rank sum: 2 min(P(R <= r), P(R >= r)), capped at 1.

    ``ranks``: every observation's rank in the pooled sample, shape (n_x + n_y,), mid-ranks
    where they tie; ``statistic``: the rank sum of the first group. Under the null the first
    group is any ``n_x`` of the observations with equal probability, so R's distribution
    is the count of ``n_x``-subsets by their rank sum (half-rank units, exactly), as
    scipy's exact Mann-Whitney (no ties) and its permutation test (ties) give.
    """
    a = _doubled(np.asarray(ranks, dtype=float))
    total = int(np.sort(a)[-n_x:].sum()) if n_x else 0
    # counts[j, s]: subsets of j of the observations so far whose doubled ranks sum to s.
    counts = np.zeros((n_x + 1, total + 1))
    counts[0, 0] = 1.0
    for step in a:
        counts[1:, step:] += counts[:-1, : total + 1 - step].copy()
    dist = counts[n_x] / counts[n_x].sum()
    r = int(np.rint(2 * statistic))
    return float(min(1.0, 2.0 * min(dist[: r + 1].sum(), dist[r:].sum())))


def mann_whitney(x: object, y: object, method: Method = "auto") -> MannWhitney:
    """Mann-Whitney U test of two independent groups (two-sided).

    ``method="auto"`` gives the exact p (``rank_sum_exact``, ties and all) when the two
    groups hold at most ``EXACT_MAX`` observations together, else the normal
    approximation's; Z (tie-corrected, no continuity correction) is always given.
    """
    x, y = _independent(x, y)
    n_x, n_y = len(x), len(y)
    if n_x == 0 or n_y == 0:
        raise ValueError("a Mann-Whitney test needs observations in both groups")
    if method not in ("auto", "exact", "approx"):
        raise ValueError("method must be 'auto', 'exact' or 'approx'")
    ranks = sps.rankdata(np.concatenate([x, y]))
    r_x = float(ranks[:n_x].sum())
    u = r_x - n_x * (n_x + 1) / 2.0
    n = n_x + n_y
    _, counts = np.unique(ranks, return_counts=True)
    var = n_x * n_y / 12.0 * ((n + 1) - (counts**3 - counts).sum() / (n * (n - 1)))
    if var <= 0:
        raise ValueError("every observation is the same: the test is undefined")
    z = (min(u, n_x * n_y - u) - n_x * n_y / 2.0) / np.sqrt(var)
    asymptotic = float(2 * sps.norm.cdf(z))
    exact = method == "exact" or (method == "auto" and n <= EXACT_MAX)
    p = rank_sum_exact(ranks, n_x, r_x) if exact else asymptotic
    return MannWhitney(
        u, float(z), p, asymptotic, "exact" if exact else "asymptotic", n_x, n_y,
        r_x / n_x, float(ranks[n_x:].mean()), float(abs(z) / np.sqrt(n)),
    )  # fmt: skip


def welch_t(x: object, y: object) -> WelchT:
    """Welch's unequal-variance t-test of x against y (two-sided)."""
    x, y = _independent(x, y)
    n_x, n_y = len(x), len(y)
    if n_x < 2 or n_y < 2:
        raise ValueError("a Welch t-test needs at least two subjects in each group")
    v_x, v_y = float(x.var(ddof=1)), float(y.var(ddof=1))
    se2 = v_x / n_x + v_y / n_y
    if se2 == 0:
        raise ValueError("neither group varies: the t statistic is undefined")
    diff = float(x.mean() - y.mean())
    t = diff / np.sqrt(se2)
    df = se2**2 / ((v_x / n_x) ** 2 / (n_x - 1) + (v_y / n_y) ** 2 / (n_y - 1))
    half = sps.t.ppf(0.975, df) * np.sqrt(se2)
    pooled = np.sqrt(((n_x - 1) * v_x + (n_y - 1) * v_y) / (n_x + n_y - 2))
    return WelchT(
        float(t), float(df), float(2 * sps.t.sf(abs(t), df)), diff,
        (float(diff - half), float(diff + half)),
        float(diff / pooled) if pooled > 0 else float("nan"), n_x, n_y,
    )  # fmt: skip


def paired_t(x: object, y: object) -> PairedT:
    x, y = _paired(x, y)
    d = x - y
    n = len(d)
    if n < 2:
        raise ValueError("a paired t-test needs at least two pairs")
    mean, sd = float(d.mean()), float(d.std(ddof=1))
    if sd == 0:
        raise ValueError("every difference is the same: the t statistic is undefined")
    se = sd / np.sqrt(n)
    t = mean / se
    half = sps.t.ppf(0.975, n - 1) * se
    return PairedT(
        float(t),
        n - 1,
        float(2 * sps.t.sf(abs(t), n - 1)),
        mean,
        (float(mean - half), float(mean + half)),
        mean / sd,
    )


def trend(x: object, y: object) -> Trend:
    x, y = _paired(x, y)
    if len(x) < 3:
        raise ValueError("a trend needs at least three points")
    if np.ptp(x) == 0 or np.ptp(y) == 0:
        raise ValueError("x or y is constant: the slope's test is undefined")
    fit = sps.linregress(x, y)
    return Trend(
        float(fit.slope), float(fit.intercept), float(fit.rvalue), float(fit.pvalue), len(x)
    )


def _wide(
    df: pd.DataFrame, dv: str, within: str, subject: str, drop_incomplete: bool
) -> tuple[pd.DataFrame, tuple[str, ...]]:
    """Subjects x levels table of cell means; refuses missing or unbalanced cells."""
    for col in (dv, within, subject):
        if col not in df.columns:
            raise ValueError(f"no column {col!r} in the data")
    counts = df.groupby([subject, within], observed=True)[dv].count().unstack(within)
    levels = counts.columns
    missing = counts.isna().any(axis=1) | (counts == 0).any(axis=1)
    dropped: tuple[str, ...] = ()
    if missing.any():
        names = tuple(str(s) for s in counts.index[missing])
        if not drop_incomplete:
            raise ValueError(
                f"subjects {', '.join(names)} lack a {within} level; pass drop_incomplete=True "
                "to leave them out"
            )
        dropped = names
        counts = counts.loc[~missing]
    if len(np.unique(counts.to_numpy())) > 1:
        odd = counts.index[(counts != counts.iloc[0, 0]).any(axis=1)]
        raise ValueError(
            f"unbalanced cells: subjects {', '.join(str(s) for s in odd)} have a different "
            f"number of observations per {within} level than the others"
        )
    keep = df[df[subject].isin(counts.index)]
    wide = keep.groupby([subject, within], observed=True)[dv].mean().unstack(within)[levels]
    return wide, dropped


def rm_anova(
    df: pd.DataFrame, dv: str, within: str, subject: str, drop_incomplete: bool = False
) -> RMAnova:
    """One within-subject factor. Replicates per cell are averaged (equal counts required)."""
    wide, dropped = _wide(df, dv, within, subject, drop_incomplete)
    x = wide.to_numpy(dtype=float)
    n, k = x.shape
    if k < 2 or n < 2:
        raise ValueError("a repeated-measures ANOVA needs at least two levels and two subjects")
    grand = x.mean()
    ss_cond = n * ((x.mean(axis=0) - grand) ** 2).sum()
    ss_subj = k * ((x.mean(axis=1) - grand) ** 2).sum()
    ss_err = ((x - grand) ** 2).sum() - ss_cond - ss_subj
    df1, df2 = k - 1, (k - 1) * (n - 1)
    if ss_err <= 1e-12 * max(1.0, ((x - grand) ** 2).sum()):
        raise ValueError("the error variance is zero (every subject differs alike): F is undefined")
    f = (ss_cond / df1) / (ss_err / df2)
    p = float(sps.f.sf(f, df1, df2))
    cov = np.cov(x, rowvar=False)
    centre = np.eye(k) - 1.0 / k
    dc = centre @ cov @ centre
    gg = float(np.trace(dc) ** 2 / ((k - 1) * np.trace(dc @ dc)))
    denominator = (k - 1) * (n - 1 - (k - 1) * gg)
    # Huynh-Feldt is undefined with so few subjects that its denominator vanishes (two
    # subjects, two levels); it is capped at 1 anyway, so 1 it is.
    hf = 1.0 if denominator <= 0 else min(1.0, (n * (k - 1) * gg - 2) / denominator)
    # Mauchly's test on orthonormal contrasts (normalised Helmert).
    helmert = np.zeros((k, k - 1))
    for j in range(1, k):
        helmert[:j, j - 1] = 1.0
        helmert[j, j - 1] = -j
        helmert[:, j - 1] /= np.linalg.norm(helmert[:, j - 1])
    sc = helmert.T @ cov @ helmert
    p_dim = k - 1
    w = float(np.linalg.det(sc) / (np.trace(sc) / p_dim) ** p_dim) if p_dim > 1 else 1.0
    if p_dim > 1:
        # Chi-square approximation with Anderson's second-order term, as R's mauchly.test
        # computes it (R uses the number of levels k inside that term).
        corr = 1 - (2 * p_dim**2 + p_dim + 2) / (6 * p_dim * (n - 1))
        w2 = (
            (p_dim + 2)
            * (p_dim - 1)
            * (p_dim - 2)
            * (2 * p_dim**3 + 6 * p_dim**2 + 3 * k + 2)
            / (288 * ((n - 1) * p_dim * corr) ** 2)
        )
        chi2 = -(n - 1) * corr * np.log(w)
        dof = p_dim * (p_dim + 1) / 2 - 1
        p1, p2 = sps.chi2.sf(chi2, dof), sps.chi2.sf(chi2, dof + 4)
        mauchly_p = float(p1 + w2 * (p2 - p1))
    else:
        mauchly_p = 1.0
    return RMAnova(
        float(f),
        df1,
        df2,
        p,
        float(ss_cond / (ss_cond + ss_err)),
        gg,
        float(sps.f.sf(f, df1 * gg, df2 * gg)),
        hf,
        float(sps.f.sf(f, df1 * hf, df2 * hf)),
        w,
        mauchly_p,
        n,
        dropped,
    )


def mixed_anova(
    df: pd.DataFrame, dv: str, between: str, within: str, subject: str,
    drop_incomplete: bool = False,
) -> MixedAnova:  # fmt: skip
    """Split-plot ANOVA: ``between`` varies across subjects, ``within`` inside each.

    Replicates per cell are averaged (equal counts required, as ``rm_anova``). The sums of
    squares are the classical decomposition with group sizes as weights (what pingouin's
    ``mixed_anova`` computes; SPSS's type III differs only for unequal groups). The
    within and interaction rows carry the Greenhouse-Geisser epsilon of the pooled
    within-group covariance of the within levels, and the p it corrects.
    """
    if between not in df.columns:
        raise ValueError(f"no column {between!r} in the data")
    wide, dropped = _wide(df, dv, within, subject, drop_incomplete)
    groups_of = df.groupby(subject, observed=True)[between].nunique()
    if (groups_of > 1).any():
        odd = ", ".join(str(s) for s in groups_of.index[groups_of > 1])
        raise ValueError(f"subjects {odd} are in several {between} levels: not between-subject")
    group = df.groupby(subject, observed=True)[between].first().loc[wide.index].astype(str)
    x = wide.to_numpy(dtype=float)  # (n subjects, b within levels)
    n, b = x.shape
    sizes = group.value_counts().sort_index()
    a = len(sizes)
    if a < 2 or b < 2:
        raise ValueError(f"a mixed ANOVA needs two {between} levels and two {within} levels")
    if (sizes < 2).any():
        raise ValueError(f"a mixed ANOVA needs at least two subjects in every {between} level")
    grand = x.mean()
    g = group.to_numpy()
    cells = {k: x[g == k] for k in sizes.index}  # each (n_k, b)
    ss_between = b * sum(len(c) * (c.mean() - grand) ** 2 for c in cells.values())
    ss_subjects = b * ((x.mean(axis=1) - grand) ** 2).sum()
    ss_within = n * ((x.mean(axis=0) - grand) ** 2).sum()
    ss_cells = sum(len(c) * ((c.mean(axis=0) - grand) ** 2).sum() for c in cells.values())
    ss_inter = ss_cells - ss_between - ss_within
    ss_total = ((x - grand) ** 2).sum()
    err_between = ss_subjects - ss_between
    err_within = ss_total - ss_subjects - ss_within - ss_inter
    df_a, df_b = a - 1, b - 1
    df_err_a, df_err_b = n - a, (b - 1) * (n - a)
    if err_between <= 1e-12 * max(1.0, ss_total) or err_within <= 1e-12 * max(1.0, ss_total):
        raise ValueError("an error variance is zero (subjects do not vary): F is undefined")
    # Epsilon from the within levels' covariance pooled over the groups (each group's own
    # means removed): group differences are not a departure from sphericity.
    resid = np.concatenate([c - c.mean(axis=0) for c in cells.values()])
    cov = resid.T @ resid / (n - a)
    centre = np.eye(b) - 1.0 / b
    dc = centre @ cov @ centre
    trace2 = np.trace(dc @ dc)
    gg = float(np.trace(dc) ** 2 / ((b - 1) * trace2)) if trace2 > 0 else 1.0

    def effect(source: str, ss: float, d1: int, err: float, d2: int, eps: float | None):  # type: ignore[no-untyped-def]
        f = (ss / d1) / (err / d2)
        p_gg = None if eps is None else float(sps.f.sf(f, d1 * eps, d2 * eps))
        return MixedEffect(source, float(f), d1, d2, float(sps.f.sf(f, d1, d2)),
                           float(ss / (ss + err)), eps, p_gg)  # fmt: skip

    effects = (
        effect(between, ss_between, df_a, err_between, df_err_a, None),
        effect(within, ss_within, df_b, err_within, df_err_b, gg),
        effect(f"{between} x {within}", ss_inter, df_a * df_b, err_within, df_err_b, gg),
    )
    return MixedAnova(effects, n, {str(k): int(v) for k, v in sizes.items()}, b, dropped)


def adjust(p: object, method: Literal["holm", "bonferroni", "none"] = "holm") -> np.ndarray:
    """Family-wise adjusted p-values."""
    p = np.asarray(p, dtype=float)
    m = len(p)
    if method == "none":
        return p.copy()
    if method == "bonferroni":
        return np.minimum(1.0, p * m)
    if method != "holm":
        raise ValueError("correction must be 'holm', 'bonferroni' or 'none'")
    order = np.argsort(p, kind="stable")
    stepped = np.maximum.accumulate((m - np.arange(m)) * p[order])
    out = np.empty(m)
    out[order] = np.minimum(1.0, stepped)
    return out


def pairwise(
    df: pd.DataFrame,
    dv: str,
    within: str,
    subject: str,
    test: Literal["t", "wilcoxon"] = "t",
    correction: Literal["holm", "bonferroni", "none"] = "holm",
) -> list[Comparison]:
    """Every pair of levels, paired on subjects' cell means, with adjusted p-values."""
    wide, _ = _wide(df, dv, within, subject, drop_incomplete=False)
    pairs = list(itertools.combinations(wide.columns, 2))
    results = []
    for a, b in pairs:
        r = paired_t(wide[a], wide[b]) if test == "t" else wilcoxon(wide[a], wide[b])
        results.append((str(a), str(b), r.statistic, r.pvalue))
    p_adj = adjust([r[3] for r in results], correction)
    return [
        Comparison(a, b, s, p, float(q)) for (a, b, s, p), q in zip(results, p_adj, strict=True)
    ]


def _p(p: float) -> str:
    if p < 0.001:
        return "p < .001"
    return f"p = {p:.3f}".replace("0.", ".", 1)


def _exact(result: Wilcoxon | MannWhitney) -> str:
    return " (exact)" if result.method == "exact" else ""


def apa(result: Wilcoxon | PairedT | RMAnova | MannWhitney | WelchT | MixedEffect) -> str:
    """The string a paper prints, e.g. ``t(29) = -5.95, p < .001``.

    A rank test whose p is exact says so; its Z stays the normal approximation's (SPSS's).
    """
    if isinstance(result, Wilcoxon):
        return f"Z = {result.z:.2f}, {_p(result.pvalue)}{_exact(result)}"
    if isinstance(result, MannWhitney):
        u = f"U = {result.statistic:g}"
        return f"{u}, Z = {result.z:.2f}, {_p(result.pvalue)}{_exact(result)}"
    if isinstance(result, PairedT):
        return f"t({result.df}) = {result.statistic:.2f}, {_p(result.pvalue)}"
    if isinstance(result, WelchT):
        return f"t({result.df:.1f}) = {result.statistic:.2f}, {_p(result.pvalue)}"
    if isinstance(result, RMAnova | MixedEffect):
        return f"F({result.df1}, {result.df2}) = {result.statistic:.2f}, {_p(result.pvalue)}"
    raise TypeError(f"no APA form for {type(result).__name__}")


def small_sample(
    result: Wilcoxon | PairedT | RMAnova | MannWhitney | WelchT | MixedEffect,
) -> str | None:
    """Why a result should not be read at face value for its size, or None.

    Rank tests: fewer than ``SMALL_N`` non-zero pairs (Wilcoxon; below 6, no two-sided p
    under .05 exists) or a group of fewer than ``SMALL_N`` (Mann-Whitney). t and F tests:
    error degrees of freedom below ``SMALL_DF``, too few to check the normal errors they
    assume or to trust the p they give when those are not normal.
    """
    if isinstance(result, Wilcoxon):
        if result.n < SMALL_N:
            pairs = f"{result.n} non-zero pair{'s' if result.n != 1 else ''}"
            return (f"only {pairs} (fewer than {SMALL_N}): no two-sided p below .05 is "
                    "possible")  # fmt: skip
        return None
    if isinstance(result, MannWhitney):
        smallest = min(result.n_x, result.n_y)
        if smallest < SMALL_N:
            return f"a group has only {smallest} (fewer than {SMALL_N}): read as descriptive"
        return None
    df = result.df2 if isinstance(result, RMAnova | MixedEffect) else result.df
    if df < SMALL_DF:
        return (f"only {df:g} error degrees of freedom (below {SMALL_DF}): too few to trust "
                "this p")  # fmt: skip
    return None
