"""analysis.stats against oracles (scipy, statsmodels, pingouin) and published values."""

import itertools

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps
from statsmodels.stats.anova import AnovaRM

from analysis.stats import (
    adjust,
    apa,
    mann_whitney,
    mixed_anova,
    paired_t,
    pairwise,
    rm_anova,
    small_sample,
    trend,
    welch_t,
    wilcoxon,
)

# pingouin's mixed_anova takes epsilon from the covariance pooled within groups from 0.7 on.
PINGOUIN_POOLS = tuple(int(v) for v in pg.__version__.split(".")[:2]) >= (0, 7)


def test_published_values():
    # R's sleep data as a paired t-test.
    x = [0.7, -1.6, -0.2, -1.2, -0.1, 3.4, 3.7, 0.8, 0.0, 2.0]
    y = [1.9, 0.8, 1.1, 0.1, -0.1, 4.4, 5.5, 1.6, 4.6, 3.4]
    t = paired_t(x, y)
    assert (round(t.statistic, 4), t.df, round(t.pvalue, 6)) == (-4.0621, 9, 0.002833)
    assert (round(t.ci95[0], 4), round(t.ci95[1], 4)) == (-2.4599, -0.7001)
    assert apa(t) == "t(9) = -4.06, p = .003"
    # Wilcoxon's 1945 example.
    w = wilcoxon([209, 200, 177, 169, 159, 169, 187, 198], [151, 168, 147, 164, 166, 163, 176, 188])
    assert (w.statistic, round(w.z, 4), round(w.pvalue, 4)) == (3, -2.1004, 0.0357)
    assert (w.rank_sum_pos, w.rank_sum_neg, w.direction) == (33, 3, "x>y")
    assert apa(w) == "Z = -2.10, p = .036"


pairs = st.integers(6, 40).flatmap(
    lambda n: st.tuples(
        st.lists(st.integers(-6, 6), min_size=n, max_size=n),
        st.lists(st.integers(-6, 6), min_size=n, max_size=n),
    )
)


@settings(max_examples=300, deadline=None)
@given(data=pairs)
def test_wilcoxon_matches_scipy_normal_approximation(data):
    x, y = (np.asarray(v, float) for v in data)
    d = x - y
    if (d != 0).sum() < 2:
        return
    for zero_method in ("wilcox", "pratt"):
        for correction in (False, True):
            ours = wilcoxon(x, y, zero_method=zero_method, correction=correction)
            ref = sps.wilcoxon(
                x, y, zero_method=zero_method, correction=correction, method="approx"
            )
            assert ours.statistic == pytest.approx(ref.statistic)
            assert ours.pvalue == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-12)
            assert ours.z <= 0


@settings(max_examples=200, deadline=None)
@given(data=pairs)
def test_paired_t_matches_scipy(data):
    x, y = (np.asarray(v, float) for v in data)
    if np.std(x - y) == 0:
        return
    ours, ref = paired_t(x, y), sps.ttest_rel(x, y)
    assert ours.statistic == pytest.approx(ref.statistic)
    assert ours.pvalue == pytest.approx(ref.pvalue)
    ci = ref.confidence_interval(0.95)
    assert ours.ci95 == pytest.approx((ci.low, ci.high))


def _dataset(seed: int, n: int, k: int) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    subject = rng.normal(0, 1, (n, 1))
    effect = rng.normal(0, 0.5, (1, k))
    noise = rng.normal(0, 1, (n, k)) * rng.uniform(0.5, 2.0, (1, k))  # unequal variances
    x = subject + effect + noise
    return pd.DataFrame(
        {
            "subject": np.repeat([f"s{i}" for i in range(n)], k),
            "robot": np.tile([f"r{j}" for j in range(k)], n),
            "dv": x.ravel(),
        }
    )


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(5, 30), k=st.integers(2, 5))
def test_rm_anova_matches_statsmodels_and_pingouin(seed, n, k):
    df = _dataset(seed, n, k)
    ours = rm_anova(df, "dv", "robot", "subject")
    sm = AnovaRM(df, "dv", "subject", within=["robot"]).fit().anova_table.iloc[0]
    assert ours.statistic == pytest.approx(sm["F Value"])
    assert ours.pvalue == pytest.approx(sm["Pr > F"])
    assert (ours.df1, ours.df2) == (sm["Num DF"], sm["Den DF"])
    pgr = pg.rm_anova(
        df, dv="dv", within="robot", subject="subject", correction=True, detailed=False
    )
    row = pgr.iloc[0]
    assert ours.gg_epsilon == pytest.approx(row["eps"])
    if k > 2:
        assert ours.pvalue_gg == pytest.approx(row["p_GG_corr"])
        assert ours.mauchly_w == pytest.approx(row["W_spher"])
        assert ours.mauchly_pvalue == pytest.approx(row["p_spher"])
    hf = pg.epsilon(df, dv="dv", within="robot", subject="subject", correction="hf")
    assert ours.hf_epsilon == pytest.approx(min(1.0, hf))


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(6, 25), k=st.integers(3, 5))
def test_pairwise_holm_matches_pingouin(seed, n, k):
    df = _dataset(seed, n, k)
    ours = pairwise(df, "dv", "robot", "subject", test="t", correction="holm")
    ref = pg.pairwise_tests(df, dv="dv", within="robot", subject="subject", padjust="holm")
    assert [(c.a, c.b) for c in ours] == list(zip(ref["A"], ref["B"], strict=True))
    assert [c.statistic for c in ours] == pytest.approx(list(ref["T"]))
    assert [c.pvalue_adj for c in ours] == pytest.approx(list(ref["p_corr"]))
    bonf = pairwise(df, "dv", "robot", "subject", correction="bonferroni")
    assert [c.pvalue_adj for c in bonf] == pytest.approx(
        np.minimum(1, [c.pvalue * len(bonf) for c in bonf])
    )


def test_rm_anova_refuses_missing_and_unbalanced_cells_naming_subjects():
    df = _dataset(1, 6, 3)
    gap = df.drop(df[(df.subject == "s2") & (df.robot == "r1")].index)
    with pytest.raises(ValueError, match="subjects s2 lack a robot level"):
        rm_anova(gap, "dv", "robot", "subject")
    kept = rm_anova(gap, "dv", "robot", "subject", drop_incomplete=True)
    assert kept.dropped == ("s2",) and kept.n == 5
    extra = pd.concat([df, df[(df.subject == "s4") & (df.robot == "r0")]])
    with pytest.raises(ValueError, match="unbalanced cells: subjects s4"):
        rm_anova(extra, "dv", "robot", "subject")


def test_apa_strings_and_adjustment():
    assert apa(rm_anova(_dataset(3, 100, 4), "dv", "robot", "subject")).startswith("F(3, 297) = ")
    np.testing.assert_allclose(adjust([0.01, 0.04, 0.03], "holm"), [0.03, 0.06, 0.06])
    np.testing.assert_allclose(adjust([0.01, 0.5], "bonferroni"), [0.02, 1.0])


def test_rm_anova_with_two_subjects_and_two_levels_has_huynh_feldt_one():
    df = pd.DataFrame({"s": [1, 1, 2, 2], "c": ["a", "b", "a", "b"], "y": [1.0, 3.0, 2.0, 3.5]})
    res = rm_anova(df, "y", "c", "s")
    assert res.hf_epsilon == 1.0 and res.gg_epsilon == pytest.approx(1.0)
    assert res.pvalue_hf == pytest.approx(res.pvalue)


def test_trend_matches_statsmodels_ols_and_refuses_constant_series():
    import statsmodels.api as sm

    rng = np.random.default_rng(3)
    x = np.arange(1, 101, dtype=float)
    y = 0.05 * x + rng.normal(0, 5, size=100)
    fit = trend(x, y)
    ols = sm.OLS(y, sm.add_constant(x)).fit()
    assert fit.slope == pytest.approx(ols.params[1], rel=1e-10)
    assert fit.intercept == pytest.approx(ols.params[0], rel=1e-10)
    assert fit.pvalue == pytest.approx(ols.pvalues[1], rel=1e-8)
    assert fit.n == 100
    with pytest.raises(ValueError, match="constant"):
        trend(x, np.full(100, 2.0))


# ---- exact p, between-subject tests and the small-sample warnings (issue 28) ----


def test_the_exact_wilcoxon_of_one_nonzero_pair_gives_p_one_and_still_reports_the_asymptotic_z():
    first, last = [0, 0, 0, 0, 1], [0, 0, 0, 0, 0]
    w = wilcoxon(first, last, method="auto")
    approx = sps.wilcoxon(first, last, method="approx")
    assert w.n == 1 and w.method == "exact"
    # The oracle is the enumeration: scipy before 1.13 answers method="exact" with zeros
    # by the normal approximation (with a warning), so it cannot be the reference here.
    assert w.pvalue == pytest.approx(_every_sign_pattern(np.array([1.0]))) == 1.0
    assert w.z == pytest.approx(-abs(approx.zstatistic)) == -1.0
    assert w.pvalue_asymptotic == pytest.approx(approx.pvalue) == pytest.approx(0.3173, abs=1e-4)
    assert apa(w) == "Z = -1.00, p = 1.000 (exact)"
    assert apa(wilcoxon(first, last)) == "Z = -1.00, p = .317"  # the SPSS default, unchanged


def _every_sign_pattern(d: np.ndarray) -> float:
    """The two-sided p of the smaller rank sum over all 2^n sign patterns (mid-ranks kept)."""
    ranks = sps.rankdata(np.abs(d))
    observed = min(ranks[d > 0].sum(), ranks[d < 0].sum())
    signs = np.array(list(itertools.product([0, 1], repeat=len(d))), dtype=bool)
    pos = (signs * ranks).sum(axis=1)
    return min(1.0, 2 * float(np.mean(pos <= observed + 1e-9)))


@settings(max_examples=150, deadline=None)
@given(
    distinct=st.lists(
        st.floats(-50, 50).filter(lambda v: abs(v) > 1e-3), min_size=1, max_size=40, unique=True
    ),
    tied=st.lists(st.integers(-3, 3), min_size=1, max_size=12),
)
def test_the_exact_wilcoxon_is_scipys_without_ties_and_every_sign_pattern_with_ties(distinct, tied):
    d = np.asarray(distinct)
    if len(np.unique(np.abs(d))) == len(d):
        ours = wilcoxon(d, np.zeros_like(d), method="exact")
        assert ours.pvalue == pytest.approx(sps.wilcoxon(d, method="exact").pvalue, rel=1e-9)
    t = np.asarray(tied, dtype=float)
    t = t[t != 0]
    if len(t):
        ours = wilcoxon(t, np.zeros_like(t), method="auto")
        assert ours.method == "exact"
        assert ours.pvalue == pytest.approx(_every_sign_pattern(t), rel=1e-9)


@pytest.mark.parametrize("m", [2, 5, 13, 21, 50])
def test_the_exact_wilcoxon_of_equal_changes_is_the_two_sided_sign_test(m):
    """Every change +-1 (a yield/pass choice): the ranks all tie, so the exact signed-rank
    test is the sign test; above 50 pairs "auto" gives the normal approximation."""
    for up in range(m + 1):
        d = np.r_[np.ones(up), -np.ones(m - up)]
        w = wilcoxon(d, np.zeros(m), method="auto")
        assert w.pvalue == pytest.approx(sps.binomtest(up, m, 0.5).pvalue, rel=1e-9)
    big = np.r_[np.ones(40), -np.ones(11)]
    w = wilcoxon(big, np.zeros(51), method="auto")
    approx = sps.wilcoxon(big, method="approx")
    assert w.method == "asymptotic" and w.pvalue == pytest.approx(approx.pvalue)
    assert wilcoxon(big, np.zeros(51), method="exact").pvalue == pytest.approx(
        sps.binomtest(40, 51, 0.5).pvalue
    )


def _every_split(x: np.ndarray, y: np.ndarray) -> float:
    """Two-sided p of x's rank sum over every way to choose len(x) of the pooled ranks."""
    ranks = sps.rankdata(np.r_[x, y])
    observed = ranks[: len(x)].sum()
    sums = np.array([ranks[list(c)].sum()
                     for c in itertools.combinations(range(len(ranks)), len(x))])  # fmt: skip
    low, high = np.mean(sums <= observed + 1e-9), np.mean(sums >= observed - 1e-9)
    return min(1.0, 2 * float(min(low, high)))


@settings(max_examples=100, deadline=None)
@given(
    x=st.lists(st.integers(0, 4), min_size=1, max_size=6),
    y=st.lists(st.integers(0, 4), min_size=1, max_size=6),
    seed=st.integers(0, 10_000),
)
def test_mann_whitney_matches_scipy_and_every_split_of_the_ranks(x, y, seed):
    x, y = np.asarray(x, float), np.asarray(y, float)
    if np.ptp(np.r_[x, y]) == 0:
        with pytest.raises(ValueError, match="every observation is the same"):
            mann_whitney(x, y)
        return
    ours = mann_whitney(x, y)
    ref = sps.mannwhitneyu(x, y, alternative="two-sided", method="asymptotic",
                           use_continuity=False)  # fmt: skip
    assert ours.statistic == pytest.approx(ref.statistic)
    assert ours.pvalue_asymptotic == pytest.approx(ref.pvalue, rel=1e-9)
    assert ours.method == "exact" and ours.pvalue == pytest.approx(_every_split(x, y), rel=1e-9)
    # Without ties, scipy's own exact distribution, up to 50 observations.
    rng = np.random.default_rng(seed)
    n_x = int(rng.integers(1, 25))
    values = rng.permutation(50).astype(float)  # distinct: no ties within or across
    a, b = values[:n_x], values[n_x : n_x + int(rng.integers(1, 50 - n_x + 1))]
    assert mann_whitney(a, b).pvalue == pytest.approx(
        sps.mannwhitneyu(a, b, method="exact").pvalue, rel=1e-9
    )


@settings(max_examples=100, deadline=None)
@given(
    x=st.lists(st.integers(-1000, 1000), min_size=2, max_size=30),
    y=st.lists(st.integers(-1000, 1000), min_size=2, max_size=30),
)
def test_welch_t_matches_scipy_and_pingouin(x, y):
    x, y = np.asarray(x) / 10, np.asarray(y) / 10
    if np.var(x) + np.var(y) < 1e-6:
        return
    ours = welch_t(x, y)
    ref = sps.ttest_ind(x, y, equal_var=False)
    assert ours.statistic == pytest.approx(ref.statistic, rel=1e-9)
    assert ours.pvalue == pytest.approx(ref.pvalue, rel=1e-9, abs=1e-15)
    assert ours.df == pytest.approx(ref.df, rel=1e-9)
    ci = ref.confidence_interval(0.95)
    assert ours.ci95 == pytest.approx((ci.low, ci.high), rel=1e-9, abs=1e-9)
    if np.var(x) > 0 and np.var(y) > 0:
        assert ours.d == pytest.approx(pg.compute_effsize(x, y, eftype="cohen"), rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), a=st.integers(2, 4), b=st.integers(2, 6))
def test_mixed_anova_matches_pingouin_with_unequal_groups(seed, a, b):
    rng = np.random.default_rng(seed)
    rows = []
    for g in range(a):
        for s in range(int(rng.integers(2, 9))):  # unequal group sizes
            person = rng.normal(0, 1)
            for k in range(b):
                rows.append({"subject": f"g{g}s{s}", "robot": f"r{g}", "k": k,
                             "dv": person + 0.3 * g * k + rng.normal(0, 1 + k / 3)})  # fmt: skip
    df = pd.DataFrame(rows)
    ours = mixed_anova(df, "dv", "robot", "k", "subject")
    ref = pg.mixed_anova(df, dv="dv", between="robot", within="k", subject="subject",
                         correction=True)  # fmt: skip
    resid = df.assign(dv=df["dv"] - df.groupby(["robot", "k"])["dv"].transform("mean"))
    pooled_eps = float(pg.epsilon(resid, dv="dv", within="k", subject="subject"))
    assert ours.n == df["subject"].nunique() and ours.levels == b
    for effect, (_, row) in zip(ours.effects, ref.iterrows(), strict=True):
        assert effect.statistic == pytest.approx(row["F"], rel=1e-9)
        assert (effect.df1, effect.df2) == (row["DF1"], row["DF2"])
        assert effect.pvalue == pytest.approx(row["p_unc"], rel=1e-9)
        assert effect.partial_eta_sq == pytest.approx(row["np2"], rel=1e-9)
        if effect.gg_epsilon is not None:
            # Epsilon of the covariance pooled within groups: pingouin's one-way epsilon of
            # the data with each group's level means removed (epsilon ignores the scale, so
            # its n - 1 for our n - a does not matter). pingouin's own mixed_anova pools so
            # from 0.7 on; 0.6 (the lowest tested) reports a different one, and NaN for two
            # levels, where sphericity holds by definition.
            assert effect.gg_epsilon == pytest.approx(pooled_eps, rel=1e-9)
            d1, d2 = effect.df1 * pooled_eps, effect.df2 * pooled_eps
            assert effect.pvalue_gg == pytest.approx(sps.f.sf(effect.statistic, d1, d2), rel=1e-9)
            if PINGOUIN_POOLS:
                assert effect.gg_epsilon == pytest.approx(row["eps"], rel=1e-9)
                if b > 2:
                    assert effect.pvalue_gg == pytest.approx(row["p_GG_corr"], rel=1e-9)
    crossed = df.assign(robot=np.where(df["k"] == 0, "r0", "r1"))
    with pytest.raises(ValueError, match="not between-subject"):
        mixed_anova(crossed, "dv", "robot", "k", "subject")


def test_small_samples_warn_below_six_nonzero_pairs_or_five_degrees_of_freedom():
    def changes(n):
        return wilcoxon(np.arange(1, n + 1), np.zeros(n), method="auto")

    assert "only 5 non-zero pairs" in small_sample(changes(5))
    assert changes(5).pvalue == pytest.approx(2 / 2**5)  # all five one way: still > .05
    assert small_sample(changes(6)) is None
    rng = np.random.default_rng(0)
    x = rng.normal(size=6)
    assert "only 4 error degrees of freedom" in small_sample(paired_t(x[:5], x[:5] ** 2))
    assert small_sample(paired_t(x, x**2)) is None
    two = paired_t([40.0, 41.0], [88.3, 89.5])  # the t(1) = -48.18, p = .013
    assert two.df == 1 and "only 1 error degrees of freedom" in small_sample(two)
    assert "a group has only 3" in small_sample(mann_whitney([1, 2, 3], [4, 5, 6, 7, 8, 9]))
    assert small_sample(welch_t([1, 2, 3.5], [2, 4, 6.5])).startswith("only 3.")
    assert small_sample(rm_anova(_dataset(1, 3, 2), "dv", "robot", "subject")) is not None
    assert small_sample(rm_anova(_dataset(1, 6, 2), "dv", "robot", "subject")) is None
