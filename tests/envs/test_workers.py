"""envs.workers: spawned workers that answer one request at a time, and report failures as WorkerError."""

import importlib
import multiprocessing
import os
import signal
from pathlib import Path

import pytest

from envs.workers import ProcessWorkers, WorkerError


@pytest.fixture
def servers(monkeypatch):
    """The module of test servers, importable by name in spawned workers (they inherit sys.path)."""
    monkeypatch.syspath_prepend(str(Path(__file__).parent))
    return importlib.import_module("_worker_servers")


def test_workers_answer_requests_in_parallel_with_one_thread_and_end_on_close(servers, process_ended):
    workers = ProcessWorkers(servers.Echo(), 2, name="echo")
    try:
        assert len(workers) == 2 and len(set(workers.pids)) == 2 and os.getpid() not in workers.pids
        assert [r["pid"] for r in workers.ready] == list(workers.pids)
        assert all(r["threads"] == 1 for r in workers.ready)  # one intra-op thread, set before setup
        for step in range(3):
            for j in range(2):
                workers.send(j, 10 * step + j)
            assert [workers.receive(j) for j in range(2)] == [2 * (10 * step + j) for j in range(2)]
        with pytest.raises(RuntimeError, match="echo-0 has no request to answer"):
            workers.receive(0)
        workers.send(0, 1)
        with pytest.raises(RuntimeError, match="echo-0 has not answered its previous request"):
            workers.send(0, 2)
        assert workers.receive(0) == 2
    finally:
        pids = workers.pids
        workers.close()
        workers.close()  # idempotent
    assert workers.closed and all(process_ended(pid) for pid in pids)
    with pytest.raises(RuntimeError, match="echo processes are closed"):
        workers.send(0, 1)


@pytest.fixture
def echo(servers):
    workers = ProcessWorkers(servers.Echo(), 1, name="echo")
    yield workers
    workers.close()


def test_a_failing_request_raises_with_the_workers_traceback_and_the_worker_serves_on(echo):
    echo.send(0, "raise")
    with pytest.raises(WorkerError, match=r"(?s)echo-0 failed:.*ValueError: a bad request"):
        echo.receive(0)
    echo.send(0, 4)
    assert echo.receive(0) == 8


def test_a_worker_leaves_ctrl_c_to_the_calling_process(echo):
    """SIGINT reaches the whole process group at a Ctrl-C; the worker ignores it and serves on."""
    os.kill(echo.pids[0], signal.SIGINT)
    echo.send(0, 5)
    assert echo.receive(0) == 10


def test_a_dead_worker_is_named_with_its_exit_code(echo):
    echo.send(0, "exit")
    with pytest.raises(WorkerError, match=r"echo-0 \(pid \d+\) died with exit code 3 before its answer"):
        echo.receive(0)


def test_a_failing_setup_raises_and_leaves_no_process(servers):
    before = {p.pid for p in multiprocessing.active_children()}
    with pytest.raises(WorkerError, match=r"(?s)setup-0 failed:.*RuntimeError: no model here"):
        ProcessWorkers(servers.FailingSetup(), 1, name="setup")
    assert {p.pid for p in multiprocessing.active_children()} <= before


@pytest.mark.parametrize("count", [0, -1, 1.0, True])
def test_a_bad_count_is_refused(count):
    with pytest.raises(ValueError, match="count must be a positive integer"):
        ProcessWorkers(object(), count)


def test_workers_are_refused_inside_a_daemonic_process(monkeypatch, servers):
    """Such as an AsyncVectorEnv worker: multiprocessing forbids it children; the error says what to do."""
    monkeypatch.setattr(multiprocessing, "current_process", lambda: type("P", (), {"daemon": True})())
    with pytest.raises(RuntimeError, match="cannot start inside a daemonic process .* use inference_threads there"):
        ProcessWorkers(servers.Echo(), 1)
