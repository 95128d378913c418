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


@dataclass(frozen=True)
class Wilcoxon:
    """Paired Wilcoxon signed-rank test, normal approximation (as SPSS reports it)."""

    statistic: float  # the smaller of the two rank sums
    z: float  # from the smaller rank sum, so <= 0
    pvalue: float  # two-sided
    n: int  # pairs with a non-zero difference
    n_zero: int
    rank_sum_pos: float
    rank_sum_neg: float
    direction: Literal["x<y", "x>y", "none"]
    r: float  # effect size |z| / sqrt(n)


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


def wilcoxon(
    x: object,
    y: object,
    zero_method: Literal["wilcox", "pratt"] = "wilcox",
    correction: bool = False,
) -> Wilcoxon:
    """Paired signed-rank test of x against y.

    ``zero_method="wilcox"`` drops zero differences (SPSS); ``"pratt"`` ranks
    them and then leaves their ranks out of both sums. The variance carries
    the tie correction; ``correction`` applies a 0.5 continuity correction.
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
    return Wilcoxon(
        statistic,
        float(z),
        float(2 * sps.norm.cdf(z)),
        n,
        n_zero,
        pos,
        neg,
        direction,
        float(abs(z) / np.sqrt(n)),
    )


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


def apa(result: Wilcoxon | PairedT | RMAnova) -> str:
    """The string a paper prints, e.g. ``t(29) = -5.95, p < .001``."""
    if isinstance(result, Wilcoxon):
        return f"Z = {result.z:.2f}, {_p(result.pvalue)}"
    if isinstance(result, PairedT):
        return f"t({result.df}) = {result.statistic:.2f}, {_p(result.pvalue)}"
    if isinstance(result, RMAnova):
        return f"F({result.df1}, {result.df2}) = {result.statistic:.2f}, {_p(result.pvalue)}"
    raise TypeError(f"no APA form for {type(result).__name__}")
