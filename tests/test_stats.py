"""analysis.stats against oracles (scipy, statsmodels, pingouin) and published values."""

import numpy as np
import pandas as pd
import pingouin as pg
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps
from statsmodels.stats.anova import AnovaRM

from analysis.stats import adjust, apa, paired_t, pairwise, rm_anova, trend, wilcoxon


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
