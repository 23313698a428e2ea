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
