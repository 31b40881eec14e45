"""Reliability of ensembles on dask.distributed (issue 13, item 3), on clusters started on
127.0.0.1 by the tests and always shut down:

- the table and the curves are bitwise identical in-process, on 1 worker, on 2 workers and
  on a `dask scheduler` with two `dask worker` processes;
- a worker killed in the middle of a case: the case is rerun elsewhere, the table is
  complete and identical;
- a case with an invalid parameter reports the FMU's error in its row, the others complete;
- the command line writes cases as they finish: after an interruption (SIGINT with a local
  cluster, SIGKILL in-process) every case that finished is in runs.csv, and a rerun with
  the same --out skips them and completes the table identically;
- many cases in one process do not leak threads or library copies.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import threading

import pytest

dask = pytest.importorskip("distributed")
from distributed import Client, LocalCluster  # noqa: E402

import agglomerate_fmu as af  # noqa: E402
from agglomerate_fmu.ensemble import Schema, read_runs  # noqa: E402

from ensemble_helpers import (  # noqa: E402
    DASK_BIN,
    SETTINGS,
    TIMEOUT_S,
    WEAK_DOUBLET,
    assert_curves_identical,
    assert_tables_identical,
    mixed_cases,
    process_probe,
    stop_process,
    wait_for,
)


def local_cluster(n):
    cluster = LocalCluster(
        n_workers=n,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        silence_logs=40,
    )
    client = Client(cluster, timeout=TIMEOUT_S)
    client.wait_for_workers(n, timeout=TIMEOUT_S)
    return cluster, client


@pytest.fixture(scope="module")
def reference(fmu_path):
    """The mixed cases run in this process, without Dask."""
    table = af.ensemble(mixed_cases(), "in-process", fmu=fmu_path, **SETTINGS)
    assert (table["status"] == "ok").all(), table[["status", "error"]]
    # The doublets differ from each other (the strength scatter acts): a table of
    # identical rows would make the comparisons below weak.
    doublets = table[table["structure"] == "doublet"]
    assert doublets["peak_force_n"].nunique() == len(doublets)
    assert (doublets["broken_bonds"] > 0).sum() == 3
    return table


@pytest.fixture(scope="module")
def cluster1():
    cluster, client = local_cluster(1)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def cluster2():
    cluster, client = local_cluster(2)
    yield client
    client.close()
    cluster.close()


@pytest.fixture(scope="module")
def cli_cluster(tmp_path_factory):
    """A scheduler and two workers started with the `dask scheduler` / `dask worker`
    commands, as on a real cluster; yields the scheduler's address."""
    d = tmp_path_factory.mktemp("dask-cli")
    sched_file = d / "scheduler.json"
    procs = []
    try:
        procs.append(
            subprocess.Popen(
                [str(DASK_BIN), "scheduler", "--host", "127.0.0.1", "--port", "0",
                 "--no-dashboard", "--no-show", "--scheduler-file", str(sched_file)],
                stdout=subprocess.DEVNULL, stderr=open(d / "scheduler.log", "w"),
                start_new_session=True,
            )
        )
        wait_for(lambda: sched_file.exists() and sched_file.stat().st_size > 0, "the scheduler file")
        for k in range(2):
            procs.append(
                subprocess.Popen(
                    [str(DASK_BIN), "worker", "--scheduler-file", str(sched_file),
                     "--nthreads", "1", "--nworkers", "1", "--host", "127.0.0.1",
                     "--no-dashboard", "--local-directory", str(d / f"w{k}")],
                    stdout=subprocess.DEVNULL, stderr=open(d / f"worker{k}.log", "w"),
                    start_new_session=True,
                )
            )
        address = json.loads(sched_file.read_text())["address"]
        with Client(address, timeout=TIMEOUT_S) as c:
            c.wait_for_workers(2, timeout=TIMEOUT_S)
        yield address
    finally:
        for p in reversed(procs):
            stop_process(p)


# ---------------------------------------------------------------------------------------
# Determinism
# ---------------------------------------------------------------------------------------


def test_one_worker_is_identical_to_in_process(fmu_path, reference, cluster1):
    table = af.ensemble(mixed_cases(), cluster1, fmu=fmu_path, **SETTINGS)
    assert_tables_identical(reference, table)
    assert_curves_identical(reference.attrs["curves"], table.attrs["curves"])


def test_two_workers_are_identical_to_in_process(fmu_path, reference, cluster2):
    seen = []
    table = af.ensemble(mixed_cases(), cluster2, fmu=fmu_path, on_result=lambda r: seen.append(r["case"]), **SETTINGS)
    assert sorted(seen) == list(range(len(mixed_cases())))
    assert_tables_identical(reference, table)
    assert_curves_identical(reference.attrs["curves"], table.attrs["curves"])
    assert table["case"].tolist() == list(range(len(table))), "rows in case order"


def test_dask_scheduler_and_worker_commands_are_identical(fmu_path, reference, cli_cluster):
    # The address as a string: ensemble connects and disconnects itself.
    table = af.ensemble(mixed_cases(), cli_cluster, fmu=fmu_path, **SETTINGS)
    assert table.attrs["workers"] == 2
    assert_tables_identical(reference, table)
    assert_curves_identical(reference.attrs["curves"], table.attrs["curves"])


# ---------------------------------------------------------------------------------------
# A killed worker, an invalid case
# ---------------------------------------------------------------------------------------


def executing(dask_worker):
    return [str(ts.key) for ts in dask_worker.state.executing]


def test_a_worker_killed_mid_case_is_rerun_elsewhere(fmu_path, reference):
    """SIGKILL of the worker process while it executes a case (a cube: about a second):
    the nanny restarts it, the scheduler reruns the case, and the table is complete and
    identical to the in-process one."""
    cluster, client = local_cluster(2)
    try:
        result = {}

        def run():
            try:
                result["table"] = af.ensemble(mixed_cases(), client, fmu=fmu_path, **SETTINGS)
            except BaseException as e:  # noqa: BLE001 - reported by the main thread
                result["error"] = e

        thread = threading.Thread(target=run)
        thread.start()

        def busy_worker():
            running = client.run(executing)
            for addr, keys in running.items():
                if any(k.startswith("agglomerate-case-") for k in keys):
                    return addr, keys
            return None

        addr, keys = wait_for(busy_worker, "a worker executing a case", interval_s=0.02)
        pid = client.run(os.getpid, workers=[addr])[addr]
        os.kill(pid, signal.SIGKILL)
        thread.join(timeout=4 * TIMEOUT_S)
        assert not thread.is_alive(), "the ensemble did not finish"
        assert "error" not in result, result.get("error")
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
        table = result["table"]
        assert (table["status"] == "ok").all(), table[["status", "error"]]
        assert_tables_identical(reference, table)
        assert_curves_identical(reference.attrs["curves"], table.attrs["curves"])
    finally:
        client.close()
        cluster.close()


def test_an_invalid_case_reports_its_error_in_its_row(fmu_path, cluster2):
    cases = [{**WEAK_DOUBLET, "seed": s, "bond_youngs_modulus": e}
             for s in (1, 2) for e in (136e6, -5.0)]
    table = af.ensemble(cases, cluster2, fmu=fmu_path, **SETTINGS)
    bad = table[table["bond_youngs_modulus"] < 0]
    good = table[table["bond_youngs_modulus"] > 0]
    assert (bad["status"] == "error").all()
    for msg in bad["error"]:
        assert "bond_youngs_modulus" in msg and "-5" in msg, msg
    assert bad["peak_force_n"].isna().all()
    assert (good["status"] == "ok").all() and (good["error"] == "").all()
    assert good["peak_force_n"].notna().all()


# ---------------------------------------------------------------------------------------
# Written as they finish: interruption and resume through the command line
# ---------------------------------------------------------------------------------------


def cli(out, *extra):
    return [sys.executable, "-m", "agglomerate_fmu", "ensemble", "--structure", "cubic_tetrahedral",
            "--seeds", "1-6", "--set", "bond_youngs_modulus=136e6", "--final-displacement", "1e-4",
            "--until-failure", "--after-failure", "2e-5", "--no-figures", "--no-progress",
            "--out", str(out), *extra]


def finished_rows(out):
    path = out / "runs.csv"
    if not path.exists():
        return 0
    lines = path.read_text().splitlines()
    return max(0, len(lines) - 1)


def interrupted_then_resumed(fmu_path, tmp_path, mode, sig):
    if sig == signal.SIGINT and signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        # pytest started in the background by a shell without job control inherits SIGINT
        # ignored, and so would the command line run below: it would not see the signal and
        # finish with 0. A user's Ctrl-C reaches a process with the default disposition;
        # a Python handler (unlike SIG_IGN) is reset to the default in the child.
        signal.signal(signal.SIGINT, signal.default_int_handler)
    out = tmp_path / "out"
    env = {**os.environ, "AGGLOMERATE_FMU": str(fmu_path)}
    p = subprocess.Popen(cli(out, *mode), env=env, start_new_session=True,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        wait_for(lambda: finished_rows(out) >= 2 or p.poll() is not None, "two finished cases",
                 timeout_s=4 * TIMEOUT_S)
        assert p.poll() is None, "the run ended before it could be interrupted:\n" + p.stdout.read()
        os.kill(p.pid, sig)
        p.wait(timeout=TIMEOUT_S)
    finally:
        stop_process(p)
    assert p.returncode != 0
    cases = af.sweep({"structure": "cubic_tetrahedral"}, seed=list(range(1, 7)),
                     bond_youngs_modulus=[136e6])
    schema = Schema(cases)
    kept = read_runs(out / "runs.csv", schema)
    curves = {f.stem for f in (out / "curves").glob("*.csv")}
    # No finished case lost: a curve is written before its row, so every curve has a row
    # (at most one case can be caught between the two writes).
    assert len(kept) >= 2
    assert len(kept) < 6, "interrupted only after the last case: nothing left to resume"
    assert len(curves - {r["case_id"] for r in kept}) <= 1
    assert all(r["status"] == "ok" for r in kept)

    rerun = subprocess.run(cli(out, *mode), env=env, capture_output=True, text=True,
                           timeout=4 * TIMEOUT_S)
    assert rerun.returncode == 0, rerun.stdout + rerun.stderr
    assert f"{len(kept)} from a previous run" in rerun.stdout
    final = read_runs(out / "runs.csv", schema)
    assert [r["case"] for r in final] == list(range(6))
    by_id = {r["case_id"]: r for r in final}
    for r in kept:  # the interrupted run's rows are kept as they were, wall time included
        assert schema.line(by_id[r["case_id"]]) == schema.line(r)

    reference = af.ensemble(cases, "in-process", fmu=fmu_path, final_displacement=1e-4,
                            until_failure=True, after_failure=2e-5)
    assert_tables_identical(reference, schema.frame(final))


def test_interrupted_local_cluster_run_loses_no_finished_case(fmu_path, tmp_path):
    interrupted_then_resumed(fmu_path, tmp_path, ["--workers", "1"], signal.SIGINT)


def test_killed_in_process_run_loses_no_finished_case(fmu_path, tmp_path):
    interrupted_then_resumed(fmu_path, tmp_path, ["--in-process"], signal.SIGKILL)


# ---------------------------------------------------------------------------------------
# No leaked threads or library copies
# ---------------------------------------------------------------------------------------

LEAK_CASES = 30


@pytest.fixture(scope="module")
def process_probes(fmu_path):
    """Runs the function every Dask task runs (run_case) on the weak doublet in a fresh
    process, 5 then 25 more times; returns the process probes before the first case, after
    5 and after 30 cases."""
    script = textwrap.dedent(
        f"""
        import json, sys
        sys.path.insert(0, {str(os.path.dirname(__file__))!r})
        from agglomerate_fmu import fmu, run_case
        from ensemble_helpers import process_probe, WEAK_DOUBLET
        settings = {{"final_displacement_m": 2e-4, "speed_m_per_s": 2e-3, "step_s": 1e-3,
                    "until_failure": True, "after_failure_m": 2e-5}}
        sha = fmu.prepare({str(fmu_path)!r}).sha256
        probes, statuses = [process_probe()], []
        for cases in (range(5), range(5, {LEAK_CASES})):
            statuses += [run_case({{**WEAK_DOUBLET, "seed": s}}, settings, sha)[0]["status"]
                         for s in cases]
            probes.append(process_probe())
        print(json.dumps({{"probes": probes, "statuses": statuses}}))
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                       timeout=4 * TIMEOUT_S)
    assert r.returncode == 0, r.stderr
    result = json.loads(r.stdout.strip().splitlines()[-1])
    assert result["statuses"] == ["ok"] * LEAK_CASES
    return result["probes"]


def test_many_cases_in_one_process_leak_no_threads_or_library(process_probes):
    """After 30 cases the process has the thread count it had before the first case and no
    mapping of the FMU's library (each case frees its instance and fmpy unloads the
    library). Fails while the FMU starts rayon's global pool in every instance and pins the
    .so (issue 9, defect 3)."""
    before, _, after = process_probes
    assert before["libraries"] == []
    assert after["threads"] == before["threads"], (
        f"{after['threads'] - before['threads']} threads more after {LEAK_CASES} cases: "
        f"{before['thread_names']} -> {after['thread_names']}"
    )
    assert after["libraries"] == [], f"the FMU library is still mapped: {after['libraries']}"


def test_library_copies_and_threads_do_not_grow_with_cases(process_probes):
    """Whatever the FMU keeps after its first instance, cases 6 to 30 add nothing: one
    extraction per process, so at most one copy of the library is ever mapped (a fresh
    extraction per case, as simulate_fmu does, would map one copy per case)."""
    _, after5, after30 = process_probes
    assert len(after30["libraries"]) <= 1, after30["libraries"]
    assert after30["libraries"] == after5["libraries"] or after30["libraries"] == []
    assert after30["threads"] <= after5["threads"], (after5["thread_names"], after30["thread_names"])


def test_many_cases_in_one_dask_worker_leak_no_threads_or_library(fmu_path):
    """The same in a Dask worker process: after a warm-up task (the worker's executor thread
    starts with the first task), 30 cases leave the worker's thread count and its mappings
    of the FMU's library as they were."""
    cluster, client = local_cluster(1)
    try:
        client.submit(sum, [1, 2], key="warm-up").result(timeout=TIMEOUT_S)
        (addr,) = client.scheduler_info()["workers"]
        before = client.run(process_probe, workers=[addr])[addr]
        cases = [{**WEAK_DOUBLET, "seed": s} for s in range(LEAK_CASES)]
        table = af.ensemble(cases, client, fmu=fmu_path, final_displacement=2e-4,
                            until_failure=True, after_failure=2e-5, keep_curves=False)
        assert (table["status"] == "ok").all()
        after = client.run(process_probe, workers=[addr])[addr]
    finally:
        client.close()
        cluster.close()
    assert after["libraries"] == [], f"the FMU library is still mapped: {after['libraries']}"
    assert after["threads"] == before["threads"], (
        f"{after['threads'] - before['threads']} threads more after {LEAK_CASES} cases: "
        f"{before['thread_names']} -> {after['thread_names']}"
    )
