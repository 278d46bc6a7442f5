"""Batch runs: seeds from the key, identical results on 1 and 2 processes and on Dask, crash-safe store, resume, reports."""

import concurrent.futures as cf
import json
import math
import os
import signal
import subprocess
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from flightcheck import batch
from flightcheck.batch import ResultStore, Settings, comparable, run_batch, run_function_batch
from flightcheck.cli import main
from planner.errors import InputError

# small but real: two cases, three algorithms, both protocols
SCENARIOS = ["paper-case1", "paper-case2"]
ALGORITHMS = ["schho", "hho", "pso"]
SETTINGS = Settings(iterations=25, budget=1500)
RUNS = 3
PROTOCOLS = ("paper", "budget")


def small_batch(out, **kw):
    kw.setdefault("write_report", False)
    return run_batch(SCENARIOS, ALGORITHMS, RUNS, PROTOCOLS, SETTINGS, out, **kw)


def by_key(records):
    return {tuple(r["key"]) if isinstance(r, dict) else r.key: comparable(r) for r in records}


def read_jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The batch on one worker, in this process."""
    out = tmp_path_factory.mktemp("ref")
    return small_batch(out, workers=1)


# ------------------------------------------------------------------------------------ seeding


def test_seeds_come_from_the_key_and_a_stable_hash():
    # fixed values: a salted hash() or an order-dependent stream would change them between processes
    assert batch.stable_hash("paper-case1") == int.from_bytes(
        __import__("hashlib").blake2b(b"paper-case1", digest_size=8).digest(), "little")
    s = batch.run_seed(1, "paper-case1", "schho", 0)
    assert s == batch.run_seed(1, "paper-case1", "schho", 0)
    others = {batch.run_seed(1, "paper-case2", "schho", 0), batch.run_seed(1, "paper-case1", "hho", 0),
              batch.run_seed(1, "paper-case1", "schho", 1), batch.run_seed(2, "paper-case1", "schho", 0)}
    assert s not in others and len(others) == 4
    code = ("from flightcheck.batch import run_seed, stable_hash; "
            "print(run_seed(1, 'paper-case1', 'schho', 0), stable_hash('x'))")
    env = dict(os.environ, PYTHONHASHSEED="123")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.split() == [str(s), str(batch.stable_hash("x"))]
    with pytest.raises(InputError):
        batch.run_seed(-1, "a", "b", 0)


def test_a_recorded_run_replays_with_plan(reference):
    from planner import Scenario, plan

    rec = next(r for r in reference.records if r.protocol == "budget" and r.algorithm == "hho")
    res = plan(Scenario.load(rec.scenario), algorithm="hho", seed=rec.seed, iterations=None,
               max_nfev=rec.max_nfev)
    assert res.cost == rec.cost and res.nfev == rec.nfev == SETTINGS.budget


def test_records_hold_the_required_fields(reference):
    assert len(reference.records) == len(SCENARIOS) * len(ALGORITHMS) * RUNS * len(PROTOCOLS)
    rec = reference.records[0]
    for key in ("scenario", "algorithm", "run", "seed", "cost", "feasible", "nfev", "time", "length",
                "avg_height", "peak_mem_bytes", "history", "history_nfev", "waypoints", "protocol"):
        assert key in rec.to_dict(), key
    assert len(rec.history) == len(rec.history_nfev) <= batch.HISTORY_POINTS
    assert rec.history_nfev[-1] == rec.nfev and rec.history[-1] == rec.cost
    assert rec.peak_mem_bytes > 0
    paper = [r for r in reference.records if r.protocol == "paper"]
    assert all(r.nit == SETTINGS.iterations for r in paper)
    assert all(r.nfev == SETTINGS.budget for r in reference.records if r.protocol == "budget")


def test_memory_is_measured_without_repeating_the_run(tmp_path, monkeypatch):
    from flightcheck import stages

    calls = []
    real = stages.plan_stage
    monkeypatch.setattr(stages, "plan_stage", lambda *a, **k: calls.append(1) or real(*a, **k))

    def measured(name, **kw):
        calls.clear()
        res = run_batch(["paper-case1"], ["pso", "hho"], 2, ("paper",), Settings(iterations=10, **kw), tmp_path / name,
                        workers=1, write_report=False)
        return res.records, len(calls)

    rss, planned = measured("rss")
    assert planned == len(rss) == 4  # each run planned once
    traced, planned = measured("traced", trace_memory=True)
    assert planned == 2 * len(traced)  # and twice to trace it
    off, planned = measured("off", memory=False)
    assert planned == len(off)
    assert by_key(rss) == by_key(traced) == by_key(off)
    assert all(r.peak_mem_bytes is None for r in off)
    # what the optimizer allocates (tens of KiB), against the whole process that ran it (~200 MiB)
    assert all(0 < r.peak_mem_bytes < 2**22 for r in traced)
    if sys.platform.startswith("linux"):
        assert all(r.peak_mem_bytes > 2**25 for r in rss)
    with pytest.raises(InputError, match="trace_memory"):
        Settings(memory=False, trace_memory=True)


# ---------------------------------------------------------------------------------- executors


@pytest.mark.parametrize("method", ["fork", "spawn"])
def test_two_processes_give_the_same_results(reference, tmp_path, monkeypatch, method):
    import multiprocessing

    if method not in multiprocessing.get_all_start_methods():
        pytest.skip(f"no {method} here")
    monkeypatch.setenv(batch.executor.START_METHOD_ENV, method)
    seen = []
    two = small_batch(tmp_path, workers=2, progress=lambda done, total: seen.append((done, total)))
    assert by_key(two.records) == by_key(reference.records)
    stored = read_jsonl(tmp_path / "results.jsonl")
    assert by_key(stored) == by_key(reference.records)
    n = len(reference.records)
    assert seen == [(i, n) for i in range(1, n + 1)]


def test_a_task_names_its_scenario_and_does_not_carry_it(tmp_path):
    import pickle

    from planner import Scenario

    scenario = Scenario.load("paper-case1")
    task = batch.path_grid([scenario], ["pso"], 1, ("paper",), SETTINGS)[0]
    assert task.scenario == "paper-case1" and len(pickle.dumps(task)) < 1000  # the scenario pickles to ~120 kB
    with pytest.raises(RuntimeError, match="no scenario 'paper-case1'"):
        batch.runner.run_task(task, scenarios={})
    assert batch.runner.run_task(task, scenarios={"paper-case1": scenario})[0].key == task.keys()[0]


def test_a_bad_start_method_is_an_input_error(monkeypatch):
    monkeypatch.setenv(batch.executor.START_METHOD_ENV, "threads")
    with pytest.raises(InputError, match="FLIGHTCHECK_START_METHOD"):
        batch.executor.start_method()


@pytest.mark.dask
def test_a_dask_cluster_gives_the_same_results(reference, tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        res = small_batch(tmp_path, scheduler=cluster.scheduler_address)
    assert by_key(res.records) == by_key(reference.records)


@pytest.mark.dask
@pytest.mark.parametrize("address,message", [("tcp://127.0.0.1:9", "cannot connect to the Dask scheduler"),
                                             ("nohost", "expected tcp://HOST:PORT"),
                                             ("foo://bar", "foo:// is not supported"),
                                             ("inproc://x", "inproc:// is not supported"),
                                             ("tls://localhost:1", "tls:// is not supported"),
                                             ("silent", "did not answer as a Dask scheduler")])
def test_an_unreachable_scheduler_is_an_input_error_before_anything_is_written(tmp_path, monkeypatch, address,
                                                                                message):
    import socket

    monkeypatch.setattr(batch.executor, "DASK_CONNECT_TIMEOUT", 1.0)
    out = tmp_path / "out"
    with socket.socket() as listener:  # accepts connections (the kernel does) and never answers
        listener.bind(("127.0.0.1", 0))
        listener.listen()
        if address == "silent":
            address = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
        with pytest.raises(InputError, match=message):
            run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), out, write_report=False,
                      scheduler=address)
    assert not out.exists()


@pytest.mark.dask
def test_a_service_that_is_not_dask_is_an_input_error(tmp_path, monkeypatch):
    import socket
    import threading

    monkeypatch.setattr(batch.executor, "DASK_CONNECT_TIMEOUT", 1.0)
    with socket.socket() as listener:  # an SSH server's greeting, read as a message length of exabytes
        listener.bind(("127.0.0.1", 0))
        listener.listen()

        def greet():
            for _ in range(3):
                try:
                    conn, _ = listener.accept()
                except OSError:
                    return
                conn.sendall(b"SSH-2.0-OpenSSH_9.6\r\n")

        threading.Thread(target=greet, daemon=True).start()
        address = f"tcp://127.0.0.1:{listener.getsockname()[1]}"
        with pytest.raises(InputError, match=f"{address} accepts connections but did not answer as a Dask scheduler"):
            run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                      write_report=False, scheduler=address)
    assert not (tmp_path / "out").exists()


@pytest.mark.dask
@pytest.mark.parametrize("kind", ["paths", "functions"])
def test_a_scheduler_that_gets_no_worker_is_an_input_error(tmp_path, kind):
    from distributed import LocalCluster

    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(InputError, match=r"has had no worker for 0.5 s; start some with 'dask worker .*', or wait "
                                             r"longer with --worker-wait"):
            if kind == "paths":
                run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                          write_report=False, scheduler=cluster.scheduler_address, worker_wait=0.5)
            else:
                run_function_batch(dims=(2,), runs=1, variants=("plain",), algorithms=["pso"], iterations=2,
                                   output_dir=tmp_path / "out", write_report=False,
                                   scheduler=cluster.scheduler_address, worker_wait=0.5)


@pytest.mark.dask
def test_an_adaptive_cluster_from_no_worker_runs_the_batch(reference, tmp_path):
    from distributed import LocalCluster

    said = []
    with LocalCluster(n_workers=0, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        # as dask-jobqueue's clusters do: workers only for queued work
        cluster.adapt(minimum=0, maximum=2, interval="100ms")
        res = small_batch(tmp_path, scheduler=cluster.scheduler_address, worker_wait=30, log=said.append)
    assert by_key(res.records) == by_key(reference.records)
    assert any("has no worker now: the runs wait for one, up to 30 s" in line for line in said), said


@pytest.mark.dask
def test_a_dask_worker_on_other_code_is_an_input_error(tmp_path, monkeypatch):
    from distributed import LocalCluster

    # the workers of this cluster are threads of this process: their digest is this module state
    monkeypatch.setattr(batch.runner, "_WORKER_CODE", ["0123456789ab"])
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(InputError, match=r"the Dask worker .* runs other flightcheck code \(0123456789ab\) "
                                             r"than this batch \([0-9a-f]{12}\); install the same flightcheck"):
            run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                      write_report=False, scheduler=cluster.scheduler_address)
    assert not (tmp_path / "out" / "results.jsonl").exists()


@pytest.mark.dask
def test_a_dask_worker_on_an_older_flightcheck_is_refused_not_killed(tmp_path):
    from distributed import LocalCluster

    # a worker process whose flightcheck has no worker_code, as every release before it
    older = tmp_path / "older"
    (older / "flightcheck" / "batch").mkdir(parents=True)
    for name in ("flightcheck/__init__.py", "flightcheck/batch/__init__.py", "flightcheck/batch/runner.py"):
        (older / name).write_text("")
    with LocalCluster(n_workers=0, processes=True, dashboard_address=None) as cluster:
        worker = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", cluster.scheduler_address,
                                   "--nthreads", "1", "--no-nanny", "--no-dashboard"],
                                  env={**os.environ, "PYTHONPATH": str(older)}, cwd=tmp_path,  # not this checkout
                                  stderr=subprocess.DEVNULL)
        try:
            with pytest.raises(InputError, match=r"the Dask worker tcp://.* cannot run this batch's code "
                                                 r"\([0-9a-f]{12}\): AttributeError: .*worker_code.*; install the "
                                                 r"same flightcheck on every worker, and restart workers"):
                run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                          write_report=False, scheduler=cluster.scheduler_address, worker_wait=30)
            assert worker.poll() is None  # refused, not shut down
        finally:
            worker.terminate()
            worker.wait(30)


@pytest.mark.dask
def test_a_failure_of_the_run_itself_on_dask_stays_an_internal_error(tmp_path, monkeypatch):
    from distributed import LocalCluster

    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(batch.runner, "run_task", broken)
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        with pytest.raises(ZeroDivisionError, match="a bug"):
            run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                      write_report=False, scheduler=cluster.scheduler_address)


@pytest.mark.dask
def test_a_cluster_whose_workers_all_go_ends_the_batch_and_records_the_session(tmp_path):
    from distributed import LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        def lose_every_worker(done, total):
            if done == 1:
                cluster.scale(0)

        with pytest.raises(InputError, match=r"has had no worker for 0.5 s.*runs done so far are kept"):
            run_batch(["paper-case1"], ["pso"], 40, ("paper",), Settings(iterations=2), tmp_path / "out",
                      write_report=False, scheduler=cluster.scheduler_address, worker_wait=0.5,
                      progress=lose_every_worker)
    recorded = len((tmp_path / "out" / "results.jsonl").read_text().splitlines())
    sessions = json.loads((tmp_path / "out" / "batch.json").read_text())["sessions"]
    assert 1 <= recorded < 40 and [e["computed"] for e in sessions] == [recorded]


@pytest.mark.dask
def test_workers_of_several_threads_get_a_note(tmp_path):
    from distributed import LocalCluster

    said = []
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, dashboard_address=None) as cluster:
        run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                  write_report=False, scheduler=cluster.scheduler_address, log=said.append)
    assert any("1 worker(s) run more than one thread" in line and "--nthreads 1" in line for line in said), said


def test_a_session_cut_short_is_in_batch_json(tmp_path):
    def interrupt(done, total):
        if done == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_batch(["paper-case1"], ["pso"], 4, ("paper",), Settings(iterations=2), tmp_path / "out",
                  write_report=False, workers=1, progress=interrupt)
    sessions = json.loads((tmp_path / "out" / "batch.json").read_text())["sessions"]
    assert [e["computed"] for e in sessions] == [2] and sessions[0]["code"] == batch.run.code_digest()


def test_the_code_digest_counts_code_only(tmp_path):
    for package, name in (("planner", "a.py"), ("flightcheck", "b.py"), ("aircraft", "c.xml")):
        (tmp_path / package).mkdir()
        (tmp_path / package / name).write_text(f"# {name}\n")
    before = batch.run.code_digest(tmp_path)
    (tmp_path / "flightcheck" / ".#b.py").symlink_to("root@host.123:1")  # an editor's lock: a link to nowhere
    (tmp_path / "planner" / ".cache").mkdir()
    (tmp_path / "planner" / ".cache" / "x.py").write_text("cached\n")
    (tmp_path / "planner" / "a.py~").write_text("a backup\n")
    assert batch.run.code_digest(tmp_path) == before
    (tmp_path / "planner" / "a.py").write_text("# edited\n")
    assert batch.run.code_digest(tmp_path) != before


@pytest.mark.dask
def test_a_dask_worker_that_joins_on_other_code_is_an_input_error(tmp_path, monkeypatch):
    from distributed import LocalCluster

    monkeypatch.setattr(batch.runner, "_WORKER_CODE", ["0123456789ab"])
    with LocalCluster(n_workers=0, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        cluster.adapt(minimum=0, maximum=1, interval="100ms")
        with pytest.raises(InputError, match=r"runs other flightcheck code \(0123456789ab\)"):
            run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                      write_report=False, scheduler=cluster.scheduler_address, worker_wait=30)


@pytest.mark.parametrize("bad", [0, -1.0, float("nan"), float("inf"), "60", True])
def test_a_bad_worker_wait_is_an_input_error(tmp_path, bad):
    with pytest.raises(InputError, match="worker_wait must be a positive number of seconds"):
        run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                  write_report=False, worker_wait=bad)
    assert not (tmp_path / "out").exists()


def test_the_window_of_tasks_in_flight_follows_a_growing_cluster():
    from flightcheck.batch.grid import FunctionTask

    done, in_flight = [], []

    class Immediate(cf.Executor):  # every task finished as it is submitted
        def submit(self, fn, *args, **kwargs):
            in_flight.append(len(in_flight) - len(done) + 1)
            future = cf.Future()
            future.set_result(["record"])
            return future

    tasks = [FunctionTask("sphere", 2, "plain", "pso", run) for run in range(6)]
    sizes = iter([1, 1])  # a cluster of one thread, then of more
    batch.executor.run_tasks(Immediate(), tasks, lambda task, records: done.append(task),
                             window=lambda: next(sizes, 3))
    assert len(done) == 6 and in_flight == [1, 1, 1, 2, 3, 1]


def test_a_second_batch_into_a_folder_being_written_is_refused(tmp_path):
    import fcntl

    out = tmp_path / "out"
    out.mkdir()
    with open(out / batch.run.LOCK_FILE, "w") as holder:  # as a running batch holds it
        holder.write("pid 4242")
        holder.flush()
        fcntl.flock(holder, fcntl.LOCK_EX)
        with pytest.raises(InputError, match=r"another batch is writing into this folder \(pid 4242\)"):
            run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), out, write_report=False)
    assert not (out / "results.jsonl").exists()
    # the holder gone (a killed batch's lock goes with it), the folder is free
    res = run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), out, write_report=False)
    assert res.computed == 1


def test_a_file_system_without_locks_runs_the_batch_unlocked(tmp_path, monkeypatch):
    import errno
    import fcntl

    def no_locks(handle, operation):
        raise OSError(errno.ENOLCK, "No locks available")

    monkeypatch.setattr(fcntl, "flock", no_locks)
    res = run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), tmp_path / "out",
                    write_report=False)
    assert res.computed == 1


def test_the_folder_stays_locked_while_the_report_is_written(tmp_path, monkeypatch):
    import flightcheck.reporting.batch as report

    out = tmp_path / "out"
    seen = []

    def second_batch_meanwhile(*args, **kwargs):
        with pytest.raises(InputError, match="another batch is writing into this folder"):
            run_batch(["paper-case1"], ["pso"], 2, ("paper",), Settings(iterations=2), out, write_report=False,
                      resume=True)
        seen.append(True)
        return {}

    monkeypatch.setattr(report, "write_path_report", second_batch_meanwhile)
    run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(iterations=2), out)
    assert seen == [True]


def test_a_worker_lost_mid_batch_says_to_resume():
    from concurrent.futures.process import BrokenProcessPool

    class Lost(cf.Executor):
        def submit(self, fn, *args):
            fut = cf.Future()
            fut.set_exception(BrokenProcessPool("A process in the process pool was terminated abruptly"))
            return fut

    with pytest.raises(InputError, match="a worker was lost mid-batch .*the same command with --resume goes on") as info:
        batch.executor.run_tasks(Lost(), ["task"], lambda task, records: None)
    assert isinstance(info.value.__cause__, BrokenProcessPool)  # shown with --debug


def _as_distributed_executor_fails():
    """The error distributed's executor sets when a finished run's future turns "lost" before it is handed over."""
    import asyncio

    from distributed import cfexecutor

    class LostAfterItFinished:  # the run's records were gathered, then the worker holding them left
        status = "lost"

        async def _result(self, raiseit=True):
            return ["record"]

    async def cascade():
        handed_over = cf.Future()
        handed_over.set_running_or_notify_cancel()
        await cfexecutor._cascade_future(LostAfterItFinished(), handed_over)
        return handed_over.exception()

    return asyncio.run(cascade())


class _Scripted(cf.Executor):
    """Runs nothing: the n-th submission (from 0) ends with ``outcome(n)``, an exception or the records."""

    def __init__(self, outcome):
        self.outcome, self.submitted = outcome, 0

    def submit(self, fn, *args):
        fut, result = cf.Future(), self.outcome(self.submitted)
        self.submitted += 1
        if isinstance(result, BaseException):
            fut.set_exception(result)
        else:
            fut.set_result(result)
        return fut


def test_a_run_whose_result_distributed_lost_on_the_way_back_is_run_again():
    done = []
    executor = _Scripted(lambda n: _as_distributed_executor_fails() if n == 0 else ["record"])
    batch.executor.run_tasks(executor, ["a", "b"], lambda task, records: done.append(task), window=1)
    assert sorted(done) == ["a", "b"] and executor.submitted == 3


def test_a_run_whose_result_is_lost_every_time_ends_as_a_lost_worker():
    executor = _Scripted(lambda n: _as_distributed_executor_fails())
    with pytest.raises(InputError, match="a worker was lost mid-batch .*--resume goes on"):
        batch.executor.run_tasks(executor, ["a"], lambda task, records: None)
    assert executor.submitted == 1 + batch.executor.LOST_RESULT_RETRIES


def test_a_run_that_fails_in_its_own_code_is_not_run_again():
    executor = _Scripted(lambda n: ValueError("not enough values to unpack"))
    with pytest.raises(ValueError, match="not enough values"):
        batch.executor.run_tasks(executor, ["a"], lambda task, records: None)
    assert executor.submitted == 1


# ----------------------------------------------------------------------------- store and resume


def test_a_killed_batch_resumes_to_the_unbroken_result(tmp_path):
    settings = Settings(iterations=150, memory=False)
    algorithms, runs = ["schho", "hho", "woa"], 8
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "flightcheck", "batch", "paper-case3", "--algorithms", ",".join(algorithms),
           "--runs", str(runs), "--iterations", "150", "--workers", "1", "--output-dir", str(out)]
    # the CLI measures memory too; that changes no result field, only the time taken
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and results.read_bytes().count(b"\n") >= 3:
                break
            time.sleep(0.005)
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    before = results.read_bytes().count(b"\n")
    total = len(algorithms) * runs
    assert 3 <= before < total, "the batch should have been killed mid-run"

    resumed = run_batch(["paper-case3"], algorithms, runs, ("paper",), Settings(iterations=150), out,
                        resume=True, write_report=False, workers=1)
    assert resumed.skipped >= before and resumed.computed == total - resumed.skipped
    stored = read_jsonl(results)
    keys = [tuple(r["key"]) for r in stored]
    assert len(keys) == len(set(keys)) == total  # nothing repeated, nothing dropped

    unbroken = run_batch(["paper-case3"], algorithms, runs, ("paper",), settings, tmp_path / "unbroken",
                         write_report=False, workers=1)
    assert by_key(stored) == by_key(unbroken.records)


def test_a_torn_last_line_is_ignored_and_cut_before_appending(reference, tmp_path):
    out = tmp_path / "torn"
    out.mkdir()
    src = sorted(reference.records, key=lambda r: r.key)
    lines = [json.dumps(r.to_dict()) + "\n" for r in src]
    (out / "results.jsonl").write_text("".join(lines[:-2]) + lines[-2][: len(lines[-2]) // 2])
    store = ResultStore(out / "results.jsonl")
    assert len(store.load()) == len(src) - 2  # a read ignores the fragment and leaves the file alone
    assert not (out / "results.jsonl").read_text().endswith("\n")
    # the manifest of the original batch, so that resume accepts the folder
    small_batch(tmp_path / "fresh", workers=1)
    (out / "batch.json").write_text((tmp_path / "fresh" / "batch.json").read_text())
    res = small_batch(out, resume=True, workers=1)
    assert res.computed == 2 and res.skipped == len(src) - 2
    text = (out / "results.jsonl").read_text()
    assert text.endswith("\n") and text.count("\n") == len(src)
    assert by_key(read_jsonl(out / "results.jsonl")) == by_key(reference.records)


def test_the_store_hands_each_append_to_the_os_and_fsyncs_at_most_every_interval(reference, tmp_path, monkeypatch):
    synced = []
    real = os.fsync
    monkeypatch.setattr(batch.store.os, "fsync", lambda fd: synced.append(fd) or real(fd))
    store = ResultStore(tmp_path / "lazy.jsonl", sync_interval=3600)
    for r in reference.records[:5]:
        store.append([r])
        assert len(ResultStore(tmp_path / "lazy.jsonl").load()) == len(store.load())  # readable at once
    assert len(store.load()) == 5 and len(synced) == 1  # the first append syncs, the next ones wait
    store.close()
    assert len(synced) == 2
    eager = ResultStore(tmp_path / "eager.jsonl", sync_interval=0)
    for r in reference.records[:3]:
        eager.append([r])
    eager.close()  # nothing left to sync
    assert len(synced) == 5


def test_a_batch_from_before_trace_memory_resumes_only_tracing(tmp_path):
    from flightcheck.batch.store import check_manifest

    def manifest(settings):
        return {"kind": "paths", "settings": asdict(settings)}

    old = manifest(Settings())
    del old["settings"]["trace_memory"]  # written before the setting existed, when memory meant tracing
    (tmp_path / "batch.json").write_text(json.dumps(old))
    with pytest.raises(InputError, match="trace_memory = True"):
        check_manifest(tmp_path, manifest(Settings()), resume=True)
    check_manifest(tmp_path, manifest(Settings(trace_memory=True)), resume=True)
    old["settings"]["memory"] = False
    (tmp_path / "batch.json").write_text(json.dumps(old))
    check_manifest(tmp_path, manifest(Settings(memory=False)), resume=True)


def test_a_damaged_line_before_the_last_is_an_error(reference, tmp_path):
    p = tmp_path / "results.jsonl"
    good = json.dumps(reference.records[0].to_dict())
    p.write_text(f"{good}\nnot json\n{good}\n")
    with pytest.raises(InputError, match="line 2"):
        ResultStore(p).load()


def test_resume_needs_the_same_settings_and_a_fresh_folder_needs_no_results(reference, tmp_path):
    small_batch(tmp_path, workers=1)
    with pytest.raises(InputError, match="--resume"):
        small_batch(tmp_path, workers=1)
    with pytest.raises(InputError, match="iterations"):
        run_batch(SCENARIOS, ALGORITHMS, RUNS, PROTOCOLS, Settings(iterations=26, budget=1500), tmp_path,
                  resume=True, write_report=False, workers=1)
    again = small_batch(tmp_path, resume=True, workers=1)
    assert again.computed == 0 and by_key(again.records) == by_key(reference.records)
    # more runs later: only the new ones are computed
    more = run_batch(SCENARIOS, ["pso"], RUNS + 1, ("paper",), SETTINGS, tmp_path, resume=True, write_report=False,
                     workers=1)
    assert more.computed == len(SCENARIOS) and more.skipped == len(SCENARIOS) * RUNS


def test_resume_names_a_damaged_manifest_or_record_as_bad_input(tmp_path):
    import json

    small_batch(tmp_path, workers=1)
    manifest = tmp_path / "batch.json"
    kept = manifest.read_text()
    manifest.write_text("[]")
    with pytest.raises(InputError, match="batch.json: not a batch manifest"):
        small_batch(tmp_path, resume=True, workers=1)
    manifest.write_text(kept)
    results = tmp_path / "results.jsonl"
    lines = results.read_text().splitlines()
    first = json.loads(lines[0])
    first["cost"] = "abc"
    results.write_text("\n".join([json.dumps(first), *lines[1:]]) + "\n")
    with pytest.raises(InputError, match="line 1: field 'cost' must be float \\| None, got 'abc'"):
        small_batch(tmp_path, resume=True, workers=1)


@pytest.fixture(scope="module")
def finished_folder(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished")
    small_batch(out, workers=1)
    return out


def _edit_manifest(doc):
    yield "settings.wind_speed must be a number of m/s, got \\[1\\]", {**doc, "settings": {
        **{k: v for k, v in doc["settings"].items() if k != "wind"}, "wind_speed": [1]}}
    yield "scenario_sha256 must be an object of scenario names to digests", {**doc, "scenario_sha256": [1]}
    name = next(iter(doc["scenario_sha256"]))
    yield f"scenario_sha256.{name} must be a hex digest, got 5", {**doc, "scenario_sha256": {name: 5}}
    yield "kind must be a string, got 3", {**doc, "kind": 3}
    session = doc["sessions"][0]
    yield "sessions must be a list", {**doc, "sessions": "x"}
    yield "sessions\\[1\\] must be an object", {**doc, "sessions": [session, 7]}
    yield "sessions\\[0\\].code must be a string, a finite number or null", {
        **doc, "sessions": [{**session, "code": ["x"]}]}
    yield "sessions\\[0\\].code must be a code digest", {**doc, "sessions": [{**session, "code": 12}]}
    yield "sessions\\[0\\].computed must be a count of runs, got \"4\"", {**doc, "sessions": [{**session, "computed": "4"}]}
    yield "sessions\\[0\\].numpy must be a string, a finite number or null, got NaN", {
        **doc, "sessions": [{**session, "numpy": math.nan}]}


def _edit_record(rec):
    yield "field 'key' must be a list of names, counts and nulls", {**rec, "key": [rec["key"][0], [0]]}
    yield "field 'waypoints' must be a list of at least two \\[x, y, z\\] points", {**rec, "waypoints": [1.0, 2.0, 3.0]}
    yield "field 'waypoints' must be", {**rec, "waypoints": [[1, 2, 3], [4, 5]]}
    yield "field 'length' must be a finite number of magnitude at most 1e\\+15", {**rec, "length": 10**30}
    yield "field 'avg_height' must be a finite number", {**rec, "avg_height": 1e300}
    yield "field 'history_nfev' must be a non-empty list of evaluation counts", {**rec, "history_nfev": []}
    yield "field 'history_nfev' must be a non-empty list", {**rec, "history_nfev": ["a"] * len(rec["history"])}
    yield "fields 'history' and 'history_nfev' must be as long as each other", {**rec, "history": rec["history"] + [1.0]}
    yield "field 'terms' must be a non-empty list of numbers", {**rec, "terms": ["x"]}
    yield "field 'seed' must be a non-negative integer seed", {**rec, "seed": -1}
    yield "field 'cost' must be a finite number of magnitude at most 1e\\+15, got nan", {**rec, "cost": math.nan}


@pytest.mark.parametrize("case", range(10))
def test_resume_names_the_damaged_key_of_a_manifest_and_leaves_the_folder_as_it_was(finished_folder, tmp_path, case):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(finished_folder, out)
    match, doc = list(_edit_manifest(json.loads((out / "batch.json").read_text())))[case]
    (out / "batch.json").write_text(json.dumps(doc))
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(InputError, match=f"batch.json: {match}") as info:
        small_batch(out, resume=True, workers=1)
    assert "\n" not in str(info.value)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


@pytest.mark.parametrize("case", range(11))
def test_resume_names_the_damaged_field_of_a_record_and_leaves_the_folder_as_it_was(finished_folder, tmp_path, case):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(finished_folder, out)
    lines = (out / "results.jsonl").read_text().splitlines()
    match, doc = list(_edit_record(json.loads(lines[1])))[case]
    (out / "results.jsonl").write_text("\n".join([lines[0], json.dumps(doc), *lines[2:]]) + "\n")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    with pytest.raises(InputError, match=f"results.jsonl: line 2:? ?{match}") as info:
        small_batch(out, resume=True, workers=1)
    assert "\n" not in str(info.value)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_resume_refuses_a_line_nested_too_deep_and_a_results_file_that_never_ends(finished_folder, tmp_path):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(finished_folder, out)
    results = out / "results.jsonl"
    kept = results.read_bytes()
    results.write_bytes(b"[" * 100_000 + b"\n" + kept)
    with pytest.raises(InputError, match="results.jsonl: line 1 is not a result record \\(nested too deep\\)"):
        small_batch(out, resume=True, workers=1)
    results.unlink()
    results.symlink_to("/dev/zero")
    with pytest.raises(InputError, match="results.jsonl: not a regular file"):
        small_batch(out, resume=True, workers=1)


def test_a_results_file_that_cannot_be_written_ends_the_batch_with_one_line(tmp_path, monkeypatch):
    def on_a_full_disk(path, *args, **kwargs):  # /dev/full: every write fails with ENOSPC
        return open("/dev/full", *args, **kwargs)

    monkeypatch.setattr(batch.store, "open", on_a_full_disk, raising=False)
    with pytest.raises(InputError, match=r"results.jsonl: cannot write \(No space left on device\); the runs "
                                         r"recorded before are kept and --resume goes on"):
        small_batch(tmp_path / "out", workers=1)


def test_resume_refuses_a_scenario_file_edited_since(tmp_path):
    from planner import scenario as scenario_module

    case = tmp_path / "case.toml"
    text = (Path(scenario_module.__file__).parent / "cases" / "paper-case1.toml").read_text()
    case.write_text(text)
    s = Settings(iterations=2, memory=False)
    run_batch([str(case)], ["pso"], 1, ("paper",), s, tmp_path / "out", write_report=False, workers=1)
    case.write_text(text.replace("radius = 100.0", "radius = 160.0", 1))
    with pytest.raises(InputError, match="another version of its file"):
        run_batch([str(case)], ["pso"], 2, ("paper",), s, tmp_path / "out", resume=True, write_report=False, workers=1)


# ------------------------------------------------------------------------------------ reports


def test_the_report_renders_with_every_plot(reference, tmp_path):
    from flightcheck.reporting import batch as batch_report
    from planner import Scenario

    out = tmp_path / "report"
    scenarios = [Scenario.load(s) for s in SCENARIOS]
    manifest = {"kind": "paths", "settings": asdict(SETTINGS), "scenarios": {s: s for s in SCENARIOS},
                "algorithms": ALGORITHMS, "runs": RUNS, "protocols": list(PROTOCOLS),
                "provenance": batch.run.provenance(2, None, 12.34, 7)}
    files = batch_report.write_path_report(out, scenarios, reference.records, reference.summary, reference.claims,
                                           manifest)
    html = (out / "report.html").read_text()
    md = (out / "report.md").read_text()
    assert html.count("data:image/png;base64,") == len(batch_report.PATH_FIGURES)
    for name, caption in batch_report.PATH_FIGURES.items():
        assert (out / "figures" / name).stat().st_size > 5000, name
        assert f"(figures/{name})" in md and caption in html
    assert "Claims of the paper" in md and "equal budget" in md
    # what ran it: the times in the tables depend on the machine
    assert "software: flightcheck" in md and "numpy " in md and "2 local process(es); 7 run(s) computed in 12.3 s" in md
    header = (out / "summary.csv").read_text().splitlines()[0].split(",")
    assert header[:4] == ["scenario", "protocol", "algorithm", "runs"] and "p_value" in header
    doc = json.loads((out / "summary.json").read_text())
    assert len(doc["rows"]) == len(SCENARIOS) * len(ALGORITHMS) * len(PROTOCOLS)
    assert set(doc["claims"]) == set(PROTOCOLS)
    assert not list(out.glob(".*.tmp")) and not list((out / "figures").glob(".*.tmp"))
    assert set(files) >= {"report_html", "report_md", "summary_csv", "summary_json"}


def test_the_function_preset_matches_run_study_and_reports(capsys, tmp_path):
    from planner import functions

    code = main(["functions", "--preset", "paper", "--dims", "4", "--runs", "2", "--algorithms", "schho,pso",
                 "--iterations", "8", "--workers", "1", "--output-dir", str(tmp_path)])
    _, err = capsys.readouterr()
    assert code == 0, err
    summary = json.loads((tmp_path / "summary.json").read_text())["rows"]
    assert len(read_jsonl(tmp_path / "results.jsonl")) == 2 * 6 * 2 * 2
    for shifted in (False, True):
        rows = functions.run_study(dims=(4,), runs=2, shifted=shifted, algorithms=["schho", "pso"], iterations=8)
        got = {(r["function"], r["algorithm"]): (r["best"], r["mean"], r["std"])
               for r in summary if r["variant"] == ("shifted" if shifted else "plain")}
        for r in rows:
            assert got[(r["function"].removeprefix("shifted_"), r["algorithm"])] == (r["best"], r["mean"], r["std"])
    html = (tmp_path / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 4
    assert "Centre bias" in (tmp_path / "report.md").read_text()


# ------------------------------------------------------------------------------------ the CLI


def test_batch_command_writes_everything(capsys, tmp_path):
    code = main(["batch", "paper-case1", "--algorithms", "schho,pso", "--runs", "2", "--iterations", "10",
                 "--protocol", "both", "--max-nfev", "600", "--workers", "1", "--output-dir", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    for name in ("batch.json", "results.jsonl", "summary.csv", "summary.json", "report.html", "report.md"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert len(read_jsonl(tmp_path / "results.jsonl")) == 2 * 2 * 2
    assert "claims, paper protocol" in out
    code = main(["batch", "paper-case1", "--algorithms", "schho,pso", "--runs", "2", "--iterations", "10",
                 "--protocol", "both", "--max-nfev", "600", "--workers", "1", "--output-dir", str(tmp_path),
                 "--resume"])
    out, _ = capsys.readouterr()
    assert code == 0 and "0 run(s) now, 8 recorded before" in out


def test_a_batch_can_run_the_default_planner_beside_the_optimizers_but_a_function_study_cannot(capsys, tmp_path):
    code = main(["batch", "paper-case1", "--algorithms", "default,schho", "--runs", "2", "--iterations", "10",
                 "--workers", "1", "--output-dir", str(tmp_path / "b")])
    _, err = capsys.readouterr()
    assert code == 0, err
    records = read_jsonl(tmp_path / "b" / "results.jsonl")
    assert sorted(r["algorithm"] for r in records) == ["default", "default", "schho", "schho"]
    code = main(["functions", "--algorithms", "default", "--runs", "1", "--output-dir", str(tmp_path / "f")])
    _, err = capsys.readouterr()
    assert code == 2 and "functions: argument --algorithms: unknown algorithm 'default'" in err


@pytest.mark.parametrize("args,needle", [
    ([], "give at least one SCENARIO"),
    (["paper-case1", "--max-nfev", "100"], "--max-nfev"),
    (["paper-case1", "--protocol", "budget", "--iterations", "5"], "--iterations"),
    (["paper-case1", "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"], "not allowed with"),
    (["paper-case1", "--algorithms", "nope"], "batch: argument --algorithms: unknown algorithm 'nope'; expected one of "
                                              "cmaes, default, hho"),
    (["paper-case1", "--wind-samples", "3"], "--stage fly"),
    (["paper-case1", "--seed", "-3"], "--seed"),
    (["nowhere.toml"], "nowhere.toml"),
])
def test_batch_bad_input_exits_2_with_one_line(capsys, tmp_path, args, needle):
    code = main(["batch", *args, "--output-dir", str(tmp_path / "o")])
    _, err = capsys.readouterr()
    assert code == 2 and needle in err and err.count("\n") == 1, err


# ------------------------------------------------------------------------------ flown stages


@pytest.mark.jsbsim
@pytest.mark.casadi
@pytest.mark.slow
def test_a_flown_batch_records_each_wind_sample(tmp_path):
    s = Settings(stage="fly", iterations=40, wind_samples=2, wind=(3.0, 0.0, 0.0), memory=False)
    res = run_batch(["paper-case1"], ["schho"], 1, ("paper",), s, tmp_path, workers=1)
    assert [r.key[4] for r in res.records] == [0, 1]
    a, b = res.records
    assert a.cost == b.cost and a.wind != b.wind
    # each sample's wind is the draw check --wind-samples makes, from the seed the record holds
    from flightcheck.montecarlo import draw_wind

    for r in res.records:
        seed = np.random.SeedSequence(r.wind_seed["entropy"], spawn_key=tuple(r.wind_seed["spawn_key"]))
        assert r.wind == list(draw_wind((3.0, 0.0, 0.0), seed))
    for r in res.records:
        assert r.smooth_status and r.flight_end and isinstance(r.passed, bool)
    row = res.summary[0]
    assert row["flights"] == 2 and row["runs"] == 1 and row["pass_rate"] is not None
    assert "Feasibility of what was smoothed and flown" in (tmp_path / "report.md").read_text()
    # a resumed flight batch with one flight missing flies only that one
    lines = (tmp_path / "results.jsonl").read_text().splitlines(keepends=True)
    (tmp_path / "results.jsonl").write_text(lines[0])
    again = run_batch(["paper-case1"], ["schho"], 1, ("paper",), s, tmp_path, workers=1, resume=True, write_report=False)
    assert by_key(again.records) == by_key(res.records)
    assert len(read_jsonl(tmp_path / "results.jsonl")) == 2


@pytest.mark.casadi
def test_a_run_whose_plan_failed_does_not_pass_on_its_smoothed_trajectory(tmp_path):
    # PSO's run 0 on paper-case1 plans through the ceiling; the smoother's trajectory stays under it
    res = run_batch(["paper-case1"], ["pso"], 1, ("paper",), Settings(stage="smooth", memory=False), tmp_path,
                    workers=1, write_report=False)
    (r,) = res.records
    assert not r.feasible and r.smooth_feasible
    assert r.passed is False and res.summary[0]["pass_rate"] == 0.0


def test_a_resumed_batch_records_each_session_and_says_when_the_code_changed(tmp_path, monkeypatch):
    from flightcheck.batch import run as batch_run

    out = tmp_path / "sessions"
    first = run_batch(SCENARIOS, ALGORITHMS, RUNS - 1, PROTOCOLS, SETTINGS, out, workers=1, write_report=False)
    manifest = json.loads((out / "batch.json").read_text())
    (session,) = manifest["sessions"]
    assert session["computed"] == first.computed and session["code"] == batch_run.code_digest()
    said = []
    monkeypatch.setattr(batch_run, "code_digest", lambda: "0123456789ab")  # as after an edit of the code
    run_batch(SCENARIOS, ALGORITHMS, RUNS, PROTOCOLS, SETTINGS, out, workers=1, resume=True, log=said.append)
    sessions = json.loads((out / "batch.json").read_text())["sessions"]
    assert [e["code"] for e in sessions] == [session["code"], "0123456789ab"]
    assert any("recorded by other code" in line for line in said)
    assert "with different code" in (out / "report.md").read_text()


def _running(pid: int) -> bool:
    try:
        return "zombie" not in Path(f"/proc/{pid}/status").read_text(errors="replace")
    except OSError:
        return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG is Linux's")
def test_a_helper_process_dies_with_its_parent(tmp_path):
    # the report's figure helper and the batch workers start with die_with_parent: a parent
    # killed by a CI timeout must not leave a child holding its stdout open
    pid_file = tmp_path / "child.pid"
    script = f"""
import concurrent.futures as cf, multiprocessing, os, time
from flightcheck.batch.executor import die_with_parent

def sleep_long(path):
    open(path, "w").write(str(os.getpid()))
    time.sleep(60)

with cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("fork"), initializer=die_with_parent,
                            initargs=(os.getpid(),)) as pool:
    pool.submit(sleep_long, {str(pid_file)!r}).result()
"""
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        while not pid_file.exists() or not pid_file.read_text():
            assert time.monotonic() < deadline and proc.poll() is None, proc.stderr.read()
            time.sleep(0.01)
        child = int(pid_file.read_text())
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=10)  # EOF on the pipes: no child holds them open
        deadline = time.monotonic() + 10
        while _running(child):
            assert time.monotonic() < deadline, "the child outlived its parent"
            time.sleep(0.01)
    finally:
        proc.kill()


def test_a_dimension_given_twice_is_refused(tmp_path):
    from flightcheck.batch import run_function_batch

    with pytest.raises(InputError, match=r"dims: 2 given more than once"):
        run_function_batch(dims=(2, 2), runs=1, output_dir=tmp_path / "out")
    assert not (tmp_path / "out").exists()
