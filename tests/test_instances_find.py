"""The adaptive difficulty finder (docs/finding-instances.md): the GLM and its profile interval on synthetic data,
the adaptive loop against a fake simulator, one small real run with its resume, categorical racing, and errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

from shepherding.cli import main
from shepherding.instances import find_instances, fit_logistic, load, profile_interval
from shepherding.instances.cli import report
from shepherding.instances.find import chi2_sf, separated
from shepherding.scenario import Scenario

A, B = 3.0, -250.0  # a logistic truth: p = 0.5 at x = 0.012
X50 = -A / B


def _p(x):
    return 1 / (1 + np.exp(-(A + B * np.asarray(x, dtype=float))))


def _fake(curve, axis="density"):
    """A cheap simulator: each run's outcome is a Bernoulli draw from its own seed, so runs are reproducible."""
    calls = []

    def runner(spec, folder):
        rows = []
        for r in spec.runs():
            x = dict(r.condition)[axis]
            ok = bool(np.random.default_rng(r.seed).random() < curve(x))
            rows.append({axis: x, "success": ok, "steps": 100 if ok else 8000})
        calls.append(spec.n_runs)
        return pd.DataFrame(rows)

    runner.calls = calls
    return runner


def _draw(x, n, seed):
    rng = np.random.default_rng(seed)
    x = np.asarray(x, dtype=float)
    return x, rng.binomial(n, _p(x)).astype(float), np.full(len(x), float(n))


# --- the GLM and the interval --------------------------------------------------------------------------------


def test_chi2_tail():
    for q, df in ((3.841458820694124, 1), (5.991464547107979, 2), (7.814727903251178, 3), (9.487729036781154, 4)):
        assert chi2_sf(q, df) == pytest.approx(0.05, abs=1e-9)


def test_fit_recovers_the_curve_and_the_interval_holds_the_truth_and_shrinks():
    xs = np.linspace(0.0, 0.03, 7)
    x, k, n = _draw(xs, 30, seed=1)
    fit = fit_logistic(x, k, n)
    assert fit is not None and fit.slope_significant
    assert fit.b < 0 and fit.x_at(0.5) == pytest.approx(X50, abs=0.003)
    low, high = profile_interval(fit, x, k, n, 0.5)
    assert low < X50 < high
    x2, k2, n2 = _draw(xs, 300, seed=1)
    fit2 = fit_logistic(x2, k2, n2)
    low2, high2 = profile_interval(fit2, x2, k2, n2, 0.5)
    assert low2 < X50 < high2
    assert high2 - low2 < 0.5 * (high - low)  # ten times the data: about a third of the width
    # the profile interval's ends are where the deviance rises by chi2_1(0.95)
    from shepherding.instances.find import CHI2_95, profile_deviance

    for end in (low2, high2):
        assert profile_deviance(fit2, x2, k2, n2, 0.5, end) == pytest.approx(CHI2_95, abs=1e-6)


def test_a_flat_curve_gives_an_open_interval():
    x = np.linspace(0.0, 0.1, 6)
    k = np.array([15, 14, 16, 15, 15, 16], dtype=float)
    fit = fit_logistic(x, k, np.full(6, 30.0))
    assert fit is not None and not fit.slope_significant
    assert profile_interval(fit, x, k, np.full(6, 30.0), 0.5) == (None, None)


def test_separated_data_have_no_fit():
    x, n = np.array([0.0, 0.05, 0.1]), np.full(3, 10.0)
    assert separated(x, np.array([10.0, 0, 0]), n)
    assert separated(x, np.array([10.0, 3, 0]), n)  # quasi-complete: the slope still runs off
    assert not separated(x, np.array([10.0, 3, 1]), n)
    assert fit_logistic(x, [10, 3, 0], n) is None


# --- the adaptive loop on a fake simulator --------------------------------------------------------------------


def test_adaptive_search_reaches_the_target_within_the_budget():
    runner = _fake(_p)
    res = find_instances(Scenario(), "density", [0.5], 0.0, 0.1, runner=runner)
    est = res.estimates[0]
    assert res.stopped == "converged" and est.converged and est.bracketed
    assert est.low < X50 < est.high and est.high - est.low <= 0.005
    assert res.n_runs == sum(runner.calls) <= 300 and res.n_runs == len(res.runs)
    assert list(res.runs.columns) == ["x", "success", "steps", "round", "error"]
    # after the bracketing round, every run is spent near the boundary
    later = res.runs[res.runs["round"] > 1]
    assert (abs(later["x"] - X50) < 0.015).all()
    assert res.predict(X50) == pytest.approx(0.5, abs=0.15)
    assert res.grid_runs(51) == 1530


def test_several_targets_each_get_their_interval():
    res = find_instances(Scenario(), "density", [0.9, 0.5, 0.1], 0.0, 0.1, runner=_fake(_p), max_runs=600)
    for e in res.estimates:
        truth = (math.log(e.target / (1 - e.target)) - A) / B
        assert e.converged and e.low < truth < e.high
    assert [e.target for e in res.estimates] == [0.9, 0.5, 0.1]


def test_a_target_outside_the_range_is_reported_not_invented():
    res = find_instances(Scenario(), "density", [0.5], 0.0, 0.005, runner=_fake(_p))  # p(0.005) is still 0.85
    e = res.estimates[0]
    assert not e.bracketed and not e.converged
    assert e.value is None or not 0.0 <= e.value <= 0.005
    assert res.n_runs <= 300


def test_a_flat_response_stays_open_and_spends_the_budget():
    res = find_instances(Scenario(), "density", [0.5], 0.0, 0.1, runner=_fake(lambda x: 0.5), max_runs=120)
    e = res.estimates[0]
    assert not e.converged and (e.low is None or e.high is None or e.high - e.low > 0.005)
    assert res.stopped == "budget" and res.n_runs <= 120


def test_integer_axis_samples_integers_and_reports_the_nearest():
    runner = _fake(lambda n: 1 / (1 + math.exp((n - 43.3) / 6)), "n_sheep")
    res = find_instances(Scenario(), "n_sheep", [0.5], 10, 100, runner=runner, max_runs=600)
    e = res.estimates[0]
    assert res.kind == "integer" and all(isinstance(v, (int, np.integer)) for v in res.runs["x"])
    assert e.low < 43.3 < e.high and e.nearest == (math.floor(e.value), math.ceil(e.value))


def test_categorical_racing():
    rates = {"P1": 0.95, "P2": 0.8, "P3": 0.5, "P4": 0.3, "P5": 0.05, "P6": 0.02}
    runner = _fake(lambda v: rates[v], "pattern")
    res = find_instances(Scenario(), "pattern", [0.5], runner=runner)
    assert res.kind == "categorical" and [lv.value for lv in res.levels] == list(rates)
    assert res.estimates[0].value == "P3"
    first = runner.calls[0]
    assert first == 6 * 30 and all(c < first for c in runner.calls[1:])  # later rounds race only the undecided
    for lv in res.levels:
        assert lv.low <= lv.rate <= lv.high and lv.runs >= 30
    assert "P3" in report(res)


def test_save_and_load(tmp_path):
    res = find_instances(Scenario(n_sheep=20), "density", [0.5], 0.0, 0.1, runner=_fake(_p))
    back = load(res.save(tmp_path / "r.json"))
    assert back.estimates == res.estimates and back.fit == res.fit and back.base == res.base
    assert back.runs["x"].tolist() == res.runs["x"].tolist() and back.n_runs == res.n_runs
    text = report(back)
    assert "runs used:" in text and "(51 points)" in text and "1530 runs" in text


# --- a small real run, resumed --------------------------------------------------------------------------------


def _stored_rows(out):
    from shepherding.experiments.store import Store

    return sum(len(Store(p).read(columns=["run_id"])) for p in sorted(out.glob("round-*")))


def test_real_run_into_out_then_a_resume_runs_nothing(tmp_path):
    base = Scenario(n_sheep=10, max_steps=300)
    out = tmp_path / "find"
    kw = dict(seeds_per_point=4, max_runs=10, out=out, workers=1)
    res = find_instances(base, "density", [0.5], 0.0, 0.1, **kw)
    assert res.n_rounds == 2 and res.n_runs == 10 and res.new_runs == 10
    assert sorted(p.name for p in out.iterdir()) == ["definition.json", "found.json", "round-01", "round-02"]
    assert _stored_rows(out) == 10
    found = json.loads((out / "found.json").read_text())
    assert found["axis"] == "density" and found["n_runs"] == 10 and found["package_version"]
    assert Scenario.from_dict(found["base"]) == base
    again = find_instances(base, "density", [0.5], 0.0, 0.1, **kw)
    assert again.new_runs == 0 and _stored_rows(out) == 10
    assert again.estimates == res.estimates and again.runs["x"].tolist() == res.runs["x"].tolist()
    with pytest.raises(ValueError, match=r"different find definition.*targets"):
        find_instances(base, "density", [0.4], 0.0, 0.1, **kw)


def test_nothing_half_written_on_a_failure(tmp_path):
    calls = []
    inner = _fake(_p)

    def runner(spec, folder):
        calls.append(1)
        if len(calls) == 2:
            raise RuntimeError("the simulator broke")
        return inner(spec, folder)

    out = tmp_path / "find"
    with pytest.raises(RuntimeError):
        find_instances(Scenario(), "density", [0.5], 0.0, 0.1, out=out, runner=runner)
    assert not (out / "found.json").exists() and not list(out.glob(".*tmp"))


# --- errors: one line, before anything runs -------------------------------------------------------------------

BAD = [
    (["--target", "1.2"], "target=1.2 is outside (0, 1)"),
    (["--target", "0"], "target=0.0 is outside (0, 1)"),
    (["--axis", "densty"], "axis 'densty' is not a Scenario field; did you mean density"),
    (["--lo", "0.1", "--hi", "0.1"], "lo=0.1 must be below hi=0.1"),
    (["--lo", "-0.1"], "lo=-0.1 is invalid for density"),
    (["--hi", "1.5"], "hi=1.5 is invalid for density"),
    (["--axis", "pattern"], "axis 'pattern' is not numeric"),
    (["--seeds-per-point", "0"], "seeds_per_point=0 must be an integer >= 1"),
    (["--axis", "n_sheep", "--lo", "10.5", "--hi", "20"], "lo=10.5: n_sheep takes integers"),
    (["--width", "0"], "width=0.0 must be a number > 0"),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "out"
    base = {"--axis": "density", "--lo": "0", "--hi": "0.1"}
    for flag, value in zip(args[::2], args[1::2], strict=True):
        base[flag] = value
    argv = ["instances", "find", "--out", str(out), "--sheep", "10", "--max-steps", "100"]
    argv += [a for kv in base.items() for a in kv]
    if "--target" in args:
        argv += ["--target", args[args.index("--target") + 1]]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and err.startswith("shepherding: error: ") and message in err
    assert not out.exists()


def test_bad_input_through_the_api():
    sc = Scenario()
    with pytest.raises(ValueError, match=r"^target=1.2 is outside \(0, 1\)$"):
        find_instances(sc, "density", [1.2], 0.0, 0.1)
    with pytest.raises(ValueError, match="give both lo and hi"):
        find_instances(sc, "density", [0.5], 0.0)
    with pytest.raises(ValueError, match="is numeric: give lo and hi, not values"):
        find_instances(sc, "density", [0.5], 0.0, 0.1, values=[0.0, 0.1])
    with pytest.raises(ValueError, match="give the values"):
        find_instances(sc, "dog_start", [0.5])
    with pytest.raises(ValueError, match="max_runs=2 cannot pay"):
        find_instances(sc, "density", [0.5], 0.0, 0.1, max_runs=2)


def test_a_dotted_axis():
    runner = _fake(lambda w: 1 / (1 + math.exp(-(w - 1.0) / 0.1)), "sheep.w_dog")
    res = find_instances(Scenario(), "sheep.w_dog", [0.5], 0.5, 2.0, runner=runner)
    assert res.kind == "continuous" and res.estimates[0].low < 1.0 < res.estimates[0].high
