"""The typed surface: the vocabulary's words, Interval, CompareSettings and the one error form."""

from __future__ import annotations

import contextlib
import dataclasses
import io
import json
from typing import get_args

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from lbmstats import vocabulary as v
from lbmstats.compare import CompareSettings, compare
from lbmstats.errors import UserError
from lbmstats.posteriors import BetaPosterior, DirichletMeanPosterior


def _table(seed: int = 0, trials: int = 40) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    rows = [{"policy": p, "task": t, "trial": i, "success": bool(rng.random() < q),
             "task_completion": float(rng.integers(0, 4)) / 4}
            for t in ("T1", "T2") for p, q in (("A", 0.8), ("B", 0.4), ("C", 0.5)) for i in range(trials)]
    df = pd.DataFrame(rows)
    df.loc[df["success"], "task_completion"] = 1.0
    df["n_milestones"] = 4
    return df


def test_each_tuple_is_read_off_its_literal_and_the_strings_are_the_interface():
    pairs = [(v.Decision, v.DECISIONS), (v.Metric, v.METRICS), (v.MetricChoice, v.METRIC_CHOICES),
             (v.Mode, v.MODES), (v.Null, v.NULLS), (v.SuccessTest, v.SUCCESS_TESTS), (v.PairTest, v.PAIR_TESTS),
             (v.Correction, v.CORRECTIONS), (v.BatchCorrection, v.BATCH_CORRECTIONS),
             (v.TcPriorName, v.TC_PRIOR_NAMES), (v.IntervalKind, v.INTERVAL_KINDS)]
    for lit, values in pairs:
        assert values == get_args(lit)
    # the JSON/CLI strings (docs/json.md), unchanged
    assert v.DECISIONS == ("a>b", "b>a", "undecided")
    assert v.MODES == ("strict", "per-direction") and v.NULLS == ("independent", "discordant")
    assert v.CORRECTIONS == ("bonferroni", "holm", "shaffer") and v.SUCCESS_TESTS == ("lai", "barnard", "mcnemar")
    assert v.TC_PRIOR_NAMES == ("perks", "uniform", "bootstrap") and v.DEFAULT_TC_PRIOR == "perks"
    assert set(v.BATCH_CORRECTIONS) < set(v.CORRECTIONS) and set(v.SUCCESS_TESTS) < set(v.PAIR_TESTS)


def test_the_modules_that_named_the_words_use_the_vocabulary():
    from lbmstats import lai, pairtests, posteriors, results, sequential_family

    assert (lai.MODES, lai.NULLS, lai.DECISIONS) == (v.MODES, v.NULLS, v.DECISIONS)
    assert sequential_family.FAMILY_CORRECTIONS == v.CORRECTIONS and pairtests.CORRECTIONS == v.BATCH_CORRECTIONS
    assert tuple(posteriors.TC_PRIORS) == v.TC_PRIOR_NAMES
    # every word has its meaning stated in the outputs
    assert tuple(results.NULLS) == v.NULLS and tuple(results.MODES) == v.MODES
    assert tuple(results.CORRECTION_MEANINGS) == v.CORRECTIONS


def test_cli_choices_are_the_vocabulary():
    from lbmstats import cli
    from lbmstats.session import cli as session_cli

    for enum, values in ((cli.Metric, v.METRIC_CHOICES), (cli.Test, v.SUCCESS_TESTS), (cli.Correction, v.CORRECTIONS),
                         (cli.Null, v.NULLS), (cli.TcPrior, v.TC_PRIOR_NAMES), (cli.Mode, v.MODES),
                         (session_cli.SessionCorrection, v.CORRECTIONS)):
        assert tuple(m.value for m in enum) == values
        assert all(isinstance(m, str) for m in enum)
    assert cli.Mode.per_direction.value == "per-direction" and cli.Metric.auto == "auto"


def test_interval_is_a_named_tuple_that_unpacks_like_the_old_one():
    iv = v.Interval(0.25, 0.75)
    low, high = iv
    assert (low, high) == (iv.low, iv.high) == (iv[0], iv[1]) == (0.25, 0.75)
    assert iv == (0.25, 0.75) and json.dumps(iv) == "[0.25, 0.75]"
    beta = BetaPosterior(7, 20).interval(0.9)
    assert isinstance(beta, v.Interval)
    assert beta == pytest.approx(stats.beta.interval(0.9, 8, 14), abs=1e-12)
    hdi = BetaPosterior(7, 20).interval(0.9, kind="hdi")
    assert isinstance(hdi, v.Interval) and hdi.high - hdi.low <= beta.high - beta.low + 1e-12
    tc = DirichletMeanPosterior([0.0, 0.5, 1.0, 1.0], support=[0, 0.5, 1], seed=1, n_draws=500).interval(0.9)
    assert isinstance(tc, v.Interval) and tc.low < tc.high


def test_compare_returns_intervals_and_carries_the_settings_it_ran_with():
    df = _table()
    res = compare(df, metric="success", test="barnard")
    s = res.compare_settings
    assert isinstance(s, CompareSettings)
    assert (s.metric, s.test, s.correction, s.by) == ("success", "barnard", "bonferroni", ("domain", "condition"))
    assert res.settings["correction"] == "bonferroni" and res.settings["group_by"] == ["domain", "condition"]
    p = res.results[0].policies[0]
    assert isinstance(p.interval, v.Interval)
    assert p.interval == pytest.approx(p.posterior.interval(0.95))


def test_settings_object_and_keywords_give_the_same_comparison():
    df = _table(seed=3)
    kw = dict(metric="both", test="mcnemar", correction="holm", level=0.9, seed=5, aggregate=False, n_draws=500)
    by_kw = compare(df, **kw)
    by_obj = compare(df, CompareSettings(**kw))
    assert by_kw.to_dict() == by_obj.to_dict()
    assert by_kw.compare_settings == by_obj.compare_settings
    # keywords given with a settings object override its fields
    over = compare(df, CompareSettings(**kw), test="barnard")
    assert over.compare_settings.test == "barnard" and over.settings["test"] == "barnard"
    assert {p.test for r in over.results if r.metric == "success" for p in r.pairs} == {"barnard"}
    with pytest.raises(TypeError):
        compare(df, bogus=1)
    seen = []
    shown = compare(df, CompareSettings(**kw), progress=lambda items: seen.append(len(items)) or items)
    assert seen == [1] and shown.to_dict() == by_kw.to_dict() and shown.compare_settings.progress is None


def test_settings_defaults_are_compares_defaults():
    s = CompareSettings()
    assert (s.metric, s.alpha, s.by, s.test, s.correction, s.mode, s.null, s.level, s.seed, s.n_max, s.aggregate,
            s.tc_prior, s.n_draws, s.source, s.progress, s.override_session_correction) == (
        "auto", 0.05, None, "lai", None, "strict", "independent", 0.95, 0, None, True, "perks", 10000, "<table>",
        None, False)
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.alpha = 0.1  # type: ignore[misc]
    assert CompareSettings(by=["task", "domain"]).by == ("task", "domain")


@pytest.mark.parametrize("kwargs, message", [
    (dict(alpha=1.0), "alpha must be in (0, 1), got 1.0"),
    (dict(level=0.0), "interval level must be in (0, 1), got 0.0"),
    (dict(test="fisher"), "unknown test 'fisher' (use lai, barnard, mcnemar)"),
    (dict(correction="sidak"), "unknown correction 'sidak' (use bonferroni, holm, shaffer)"),
    (dict(metric="speed"), "unknown metric 'speed' (use success, task_completion or both)"),
    (dict(mode="lenient"), "unknown mode 'lenient' (use strict or per-direction)"),
    (dict(null="exchangeable"), "unknown null 'exchangeable' (use independent or discordant)"),
    (dict(n_max=0), "n_max must be a positive integer, got 0"),
    (dict(n_max=2.5), "n_max must be a positive integer, got 2.5"),
    (dict(tc_prior="jeffreys"), "unknown tc_prior 'jeffreys' (use perks, uniform, bootstrap)"),
    (dict(tc_prior=-1.0), "tc_prior: prior concentration must be finite and >= 0, got -1.0"),
])
def test_bad_settings_are_refused_with_one_line(kwargs, message):
    with pytest.raises(UserError) as e:
        CompareSettings(**kwargs)
    assert str(e.value) == message
    with pytest.raises(UserError) as e2:  # the same through compare's keywords, before any work
        compare(pd.DataFrame(), **kwargs)
    assert str(e2.value) == message


def test_a_sessions_unknown_correction_is_still_refused():
    df = _table()
    df["session_correction"] = "sidak"
    with pytest.raises(UserError, match=r"unknown correction 'sidak'"):
        compare(df, metric="success")


# ------------------------------------------------------------------ one user-error class, one prefix
def test_one_user_error_class_across_the_clis():
    from lbmstats.errors import OutputError, RolloutTableError
    from lbmstats.io._common import RecordError
    from lbmstats.session.errors import SessionError
    from lbmstats_policy import cli as policy_cli

    assert policy_cli.UserError is UserError
    for cls in (RolloutTableError, OutputError, SessionError, RecordError):
        assert issubclass(cls, UserError)


def test_sim_usage_error_is_the_user_error():
    pytest.importorskip("mujoco")
    from lbmstats_sim import cli as sim_cli

    assert sim_cli.UsageError is UserError
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert sim_cli.main(["run", "-t", "mug_on_coaster", "-n", "0", "-o", "x.parquet"]) == 2
    assert err.getvalue() == "lbmstats-sim: error: --trials must be >= 1, got 0\n"


def test_error_line_is_the_one_form():
    from lbmstats.entry import error_line

    assert error_line("lbmstats-policy", "bad\x1b[31m input") == "lbmstats-policy: error: bad\\x1b[31m input"


def test_lbmstats_import_errors_carry_the_lbmstats_prefix(tmp_path):
    from lbmstats import cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises(SystemExit) as e:
        cli.main(["import", "dryad", str(tmp_path / "Fig2.csv"), "-o", str(tmp_path / "x.parquet"),
                  "--letters", str(tmp_path / "l.txt")])
    assert e.value.code == 2
    assert err.getvalue() == (f"lbmstats: error: --letters {tmp_path / 'l.txt'}: the letters are written as CSV; "
                              "use a .csv name\n")


def test_policy_fail_prints_the_prefix():
    import click
    import typer

    from lbmstats_policy import cli as policy_cli

    err = io.StringIO()
    with contextlib.redirect_stderr(err), pytest.raises((typer.Exit, click.exceptions.Exit)) as e:
        policy_cli._fail("no such checkpoint")
    assert e.value.exit_code == 2
    assert err.getvalue() == "lbmstats-policy: error: no such checkpoint\n"
