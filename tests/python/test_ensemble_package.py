"""The agglomerate_fmu package without a cluster (issue 13): compress against an independent
call-by-call driver, the sweep and seed syntax, the table's text round trip, resume from
runs.csv, the Weibull fit and the figures."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest
from scipy import stats

import agglomerate_fmu as af
from agglomerate_fmu.cli import parse_seeds
from agglomerate_fmu.ensemble import Schema, read_runs

from ensemble_helpers import SETTINGS, WEAK_DOUBLET, assert_curves_identical, assert_tables_identical, bits
from fmu_helpers import output_variables, run_schedule


def test_compress_matches_the_call_by_call_driver(fmu_path, model_description):
    """compress() drives the FMU with the harness convention (input = speed * t at the end
    of each step, outputs at t = 0 and every communication point); fmu_helpers.run_schedule
    is an independent driver of the same schedule, so every output must agree bitwise.
    A wrong input convention (the value at the start of the step) would shift the curve by
    one step: 0.5 % of the displacement, far above zero tolerance."""
    u_end, speed, h = 0.25e-3, 2e-3, 1e-3
    curve = af.compress(fmu_path, structure="doublet", final_displacement=u_end, speed=speed, step=h)
    n = round(u_end / speed / h)
    times = np.array([u_end / speed * k / n for k in range(n + 1)])
    inputs = np.array([u_end * k / n for k in range(n + 1)])
    ref = run_schedule(fmu_path, {"structure": "doublet"}, times, inputs)
    names = ["time"] + [v.name for v in output_variables(model_description)]
    assert list(curve.columns) == names
    for name in names:
        assert bits(curve[name]) == bits(pd.Series(ref[name]).astype(curve[name].dtype)), name
    assert curve["applied_displacement"].iloc[-1] == pytest.approx(u_end, rel=1e-12)
    assert curve.attrs["units"]["reaction_force"] == "N"
    assert curve.attrs["units"]["time"] == "s"


def test_compress_until_failure_stops_after_the_drop(fmu_path):
    """Seed 1 of the weak doublet breaks its bond at 0.188 mm (the force falls to 0, below
    half the peak); the run stops after_failure = 0.01 mm later, not at 1 mm."""
    curve = af.compress(
        fmu_path, final_displacement=1e-3, parameters={**WEAK_DOUBLET, "seed": 1},
        until_failure=True, after_failure=0.01e-3,
    )
    broken = curve.index[curve["broken_bonds"] > 0]
    assert len(broken) > 0
    u_break = curve["applied_displacement"][broken[0]]
    # Sampled every 2 um (2 mm/s x 1 ms): the end is 5 samples after the break.
    assert curve["applied_displacement"].iloc[-1] == pytest.approx(u_break + 0.01e-3, abs=1e-9)
    assert curve["reaction_force"].iloc[-1] < 0.5 * curve["reaction_force"].max()


def test_compress_reports_the_fmu_message(fmu_path):
    with pytest.raises(af.CompressionError, match="bond_youngs_modulus.*-5"):
        af.compress(fmu_path, structure="doublet", parameters={"bond_youngs_modulus": -5.0})


def test_sweep_crosses_every_list_first_name_slowest():
    cases = af.sweep({"structure": "doublet"}, seed=[1, 2], bond_strength_cov=[0.0, 0.1, 0.2])
    assert len(cases) == 6
    assert [(c["seed"], c["bond_strength_cov"]) for c in cases] == [
        (1, 0.0), (1, 0.1), (1, 0.2), (2, 0.0), (2, 0.1), (2, 0.2)
    ]
    assert all(c["structure"] == "doublet" for c in cases)


def test_seed_syntax():
    assert parse_seeds("1-5") == [1, 2, 3, 4, 5]
    assert parse_seeds("3,1,7") == [3, 1, 7]
    assert parse_seeds("1-3,10-11") == [1, 2, 3, 10, 11]
    with pytest.raises(ValueError):
        parse_seeds("5-1")


def test_case_id_is_stable_and_depends_on_settings():
    settings = {"final_displacement_m": 1e-3, "speed_m_per_s": 2e-3, "step_s": 1e-3,
                "until_failure": False, "after_failure_m": 1e-4}
    a = af.case_id({"seed": 1, "structure": "doublet"}, settings)
    assert a == af.case_id({"structure": "doublet", "seed": np.int64(1)}, settings)
    assert a != af.case_id({"structure": "doublet", "seed": 2}, settings)
    assert a != af.case_id({"structure": "doublet", "seed": 1}, {**settings, "step_s": 2e-3})


def test_runs_csv_round_trip_is_bitwise():
    """Floats written as repr read back to the same bits, NaN and empty integers included."""
    cases = [{"seed": 1, "x": 0.1}, {"seed": 2, "x": 1 / 3}]
    schema = Schema(cases)
    rows = []
    for i, c in enumerate(cases):
        row = {"case": i, "case_id": f"id{i}", **c, "final_displacement_m": 1e-3,
               "speed_m_per_s": 2e-3, "step_s": 1e-3, "until_failure": True}
        row.update({"status": "ok", "error": "a, \"quoted\"\nmessage", "peak_force_n": math.pi * (i + 1),
                    "failure_displacement_m": math.nan, "broken_bonds": i, "fragments": None,
                    "wall_time_s": 0.1})
        rows.append(row)
    text = schema.header() + "".join(schema.line(r) for r in reversed(rows))
    import tempfile, os

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "runs.csv")
        with open(path, "w", newline="") as f:
            f.write(text + "3,id3,cut in the midd")  # an interrupted append
        back = read_runs(path, schema)
    assert len(back) == 2
    a, b = schema.frame(rows), schema.frame(back)
    assert_tables_identical(a, b)
    assert b["error"][0] == "a, \"quoted\"\nmessage"
    assert b["fragments"].isna().all() and str(b["fragments"].dtype) == "Int64"
    assert b["seed"].dtype == np.int64 and b["x"].dtype == np.float64


def test_in_process_resume_skips_finished_cases(fmu_path, tmp_path):
    """A second call with the same folder runs nothing: every row, wall time included, is
    the one written by the first call, and the curves read back bitwise."""
    cases = [{**WEAK_DOUBLET, "seed": s} for s in (1, 2, 3)]
    first = af.ensemble(cases, "in-process", fmu=fmu_path, out=tmp_path, **SETTINGS)
    assert (first["status"] == "ok").all()
    again = af.ensemble(cases, "in-process", fmu=fmu_path, out=tmp_path, **SETTINGS)
    assert again.attrs["skipped"] == 3 and again.attrs["ran"] == 0
    assert_tables_identical(first, again)
    assert bits(first["wall_time_s"]) == bits(again["wall_time_s"])
    assert_curves_identical(first.attrs["curves"], again.attrs["curves"])
    # A case more: only it runs.
    more = af.ensemble(cases + [{**WEAK_DOUBLET, "seed": 4}], "in-process", fmu=fmu_path,
                       out=tmp_path, **SETTINGS)
    assert more.attrs["skipped"] == 3 and more.attrs["ran"] == 1
    assert more["seed"].tolist() == [1, 2, 3, 4]


def test_another_ensemble_in_the_same_folder_is_refused(fmu_path, tmp_path):
    af.ensemble([{**WEAK_DOUBLET, "seed": 1}], "in-process", fmu=fmu_path, out=tmp_path, **SETTINGS)
    with pytest.raises(ValueError, match="not in this ensemble"):
        af.ensemble([{**WEAK_DOUBLET, "seed": 2}], "in-process", fmu=fmu_path, out=tmp_path,
                    **SETTINGS)


def test_weibull_fit_recovers_a_known_distribution():
    """2000 draws of a Weibull with m = 6, F0 = 80 N: the maximum-likelihood estimates have
    standard errors of about m / sqrt(n) x 0.78 = 0.1 and F0 / (m sqrt(n)) x 1.05 = 0.3 N;
    tolerances of 5 standard errors."""
    rng = np.random.default_rng(7)
    x = stats.weibull_min.rvs(6.0, scale=80.0, size=2000, random_state=rng)
    m, f0 = af.weibull_fit(x)
    assert m == pytest.approx(6.0, abs=0.5)
    assert f0 == pytest.approx(80.0, abs=1.5)
    assert all(math.isnan(v) for v in af.weibull_fit([1.0, 2.0]))


def test_figures_are_written(fmu_path, tmp_path):
    cases = [{**WEAK_DOUBLET, "seed": s} for s in (1, 2, 3, 4)]
    table = af.ensemble(cases, "in-process", fmu=fmu_path, **SETTINGS)
    paths = af.figures(table, table.attrs["curves"], tmp_path)
    assert sorted(p.name for p in paths) == ["band.png", "peak_force_vs_seed.png", "peak_force_weibull.png"]
    for p in paths:
        assert p.stat().st_size > 5000
    text = af.summary(table)
    assert "cases: 4 (ok 4" in text and "Weibull fit" in text
