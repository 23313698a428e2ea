"""The verdicts and summary text of ``python -m granflow.reproduce dt``
(docs/dt-study.md), on synthetic run summaries (no simulation)."""

from granflow.reproduce import dt_study as dt


def summary(mean: float, err: float) -> dict:
    return {k: {"mean": mean, "std_err": err} for k in dt.KEYS}


def synthetic(changes: dict, err: float) -> dict:
    """Every case: reference 1.0 at N = 200; `changes[(label, n)]` the
    relative change of every quantity (default 0) with standard error `err`."""
    data = {}
    for label, *_ in dt.CASES:
        data[(label, dt.FRACTIONS[-1])] = summary(1.0, err)
        for n in dt.FRACTIONS[:-1]:
            data[(label, n)] = summary(1.0 + changes.get((label, n), 0.0), err)
    return data


def test_verdicts_follow_the_change_and_its_band():
    first, second = dt.CASES[0][0], dt.CASES[1][0]
    # err 0.1 %: 2-sigma band of a difference = 2 * sqrt(2) * 0.1 % = 0.28 %.
    data = synthetic({(first, 10): 0.02, (first, 20): 0.009, (second, 50): 0.005}, 0.001)
    v = dt.verdicts(data)
    assert v[(first, 10)] == "outside"  # 2 % - 0.28 % > 1 %
    assert v[(first, 20)] == "undecided"  # 0.9 % + 0.28 % > 1 % > 0.9 % - 0.28 %
    assert v[(first, 50)] == "within"
    assert v[(second, 50)] == "within"  # 0.5 % + 0.28 % < 1 %
    # The cheapest N shown within in every case: 10 and 20 are not (first case).
    assert dt.recommendation(data) == 50
    data[(second, 50)] = summary(1.009, 0.001)
    assert dt.recommendation(data) == 100
    data[(second, 100)] = summary(1.009, 0.001)
    assert dt.recommendation(data) is None


def test_the_summary_names_each_n_shown_within():
    # A finer N undecided between coarser ones shown within: the text must
    # not claim "N >= 10".
    label = dt.CASES[-1][0]
    v = {(l, n): "undecided" for l, *_ in dt.CASES for n in dt.FRACTIONS[:-1]}
    for n in (10, 20, 100):
        v[(label, n)] = "within"
    text = dt.shown_within(v)
    assert f"{label}: N = 10, 20, 100" in text
    assert f"{dt.CASES[0][0]}: none" in text
    assert ">=" not in text


def test_the_chance_note_counts_the_comparisons():
    data = synthetic({}, 0.001)
    m = len(dt.CASES) * (len(dt.FRACTIONS) - 1) * len(dt.KEYS)
    assert dt.chance_note(data).startswith(f"Of {m} comparisons, about {0.05 * m:.0f} ")


def first_order(b: float, err: float, bump: dict = None) -> dict:
    """Every case and quantity: y(N) = 1 + b / N exactly (plus `bump[N]`),
    standard error `err`."""
    bump = bump or {}
    return {
        (label, n): summary(1.0 + b / n + bump.get(n, 0.0), err)
        for label, *_ in dt.CASES
        for n in dt.FRACTIONS
    }


def test_chi2_survival_matches_the_tables():
    # Critical values of the chi-square distribution (p = 0.05 and 0.01).
    for x, k, p in [(3.841, 1, 0.05), (5.991, 2, 0.05), (7.815, 3, 0.05), (11.345, 3, 0.01), (9.488, 4, 0.05)]:
        assert abs(dt.chi2_sf(x, k) - p) < 2e-4, (x, k)
    assert dt.chi2_sf(0.0, 3) == 1.0


def test_the_fit_recovers_a_first_order_error_and_its_limit():
    pts = [(n, 2.0 * (1 - 0.4 / n), 1e-3) for n in dt.FRACTIONS]
    f = dt.fit_first_order(pts)
    assert abs(f["a"] - 2.0) < 1e-12 and abs(f["b"] + 0.8) < 1e-10
    assert f["chi2"] < 1e-18 and f["p"] == 1.0
    e, se = dt.fit_error(f, 20)
    assert abs(e + 0.02) < 1e-12  # -0.4 / 20
    # The error of e grows with the data's: zero residuals, so no Birge scaling.
    assert 0 < se < 1e-3


def test_fit_verdicts_decide_where_single_differences_cannot():
    # b = -0.3: errors 3 %, 1.5 %, 0.6 %, 0.3 %, 0.15 % at N = 10 ... 200;
    # standard error 0.3 % per run: the run-by-run bands (~0.85 %) leave
    # N = 20 and 50 undecided, the fit over five runs does not.
    data = first_order(-0.3, 0.003)
    v, fv = dt.verdicts(data), dt.fit_verdicts(data)
    label = dt.CASES[0][0]
    assert v[(label, 20)] == "undecided" and v[(label, 50)] == "undecided"
    assert fv[(label, 10)] == "outside" and fv[(label, 20)] == "outside"
    assert fv[(label, 50)] == "within" and fv[(label, 200)] == "within"
    assert dt.fit_recommendation(data) == 50


def test_a_fit_that_does_not_describe_the_data_is_rejected():
    # A 5 % jump at N = 50 alone, with 0.1 % errors: chi^2 in the hundreds.
    data = first_order(-0.1, 0.001, bump={50: 0.05})
    f = dt.fits(data)[(dt.CASES[0][0], dt.KEYS[0])]
    assert f["p"] < dt.MODEL_P_MIN
    fv = dt.fit_verdicts(data)
    assert all(fv[(label, n)] == "model rejected" for label, *_ in dt.CASES for n in dt.FRACTIONS)
    assert dt.fit_recommendation(data) is None


def test_a_failed_run_fails_its_case_only():
    data = first_order(-0.1, 0.001)
    first, second = dt.CASES[0][0], dt.CASES[1][0]
    data[(first, 10)] = {"error": "blew up"}
    fv = dt.fit_verdicts(data)
    assert fv[(first, 50)] == "failed"
    assert fv[(second, 50)] == "within"
    assert dt.fit_recommendation(data) is None


def test_saved_runs_read_back_the_same(tmp_path):
    data = first_order(-0.2, 0.002)
    for r in data.values():
        r.update(steps=10, _wall=1.0, particle_steps_per_second=1e7)
    path = tmp_path / "dt-study.json"
    dt.save_data(data, str(path), "on a test machine")
    assert dt.load_data(str(path)) == (data, "on a test machine")


def test_jobs_below_one_is_refused(capsys):
    import pytest

    from granflow.reproduce.__main__ import main

    with pytest.raises(SystemExit) as e:
        main(["dt", "--jobs", "0"])
    assert e.value.code == 2
    assert "--jobs must be a whole number >= 1, got 0" in capsys.readouterr().err
