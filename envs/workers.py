"""Persistent worker processes that answer one request at a time each (the ``inference_processes`` of
:mod:`envs.core`).

    workers = ProcessWorkers(server, count=1, name="cvae-reloc-inference")   # spawns, waits for "ready"
    workers.send(0, request)          # returns at once: the worker starts on it
    ...                               # the caller does its own share meanwhile
    reply = workers.receive(0)        # the worker's answer, or WorkerError naming what went wrong
    workers.close()

``server`` is a picklable object with ``setup() -> ready`` (run once in the worker, its result returned by
:attr:`ProcessWorkers.ready`) and ``__call__(request) -> reply``. The workers are started with the
``spawn`` method: the calling process usually holds a GL context and torch's thread pools, which a
forked child must not inherit. So, as with any spawned process, a script that creates them needs the
``if __name__ == "__main__":`` guard. Each worker sets torch to one intra-op thread before its setup
and ignores Ctrl-C (the calling process handles it and ends the workers). A
worker's exception comes back as :class:`WorkerError` with its traceback; a worker that dies (killed,
out of memory) raises :class:`WorkerError` with its exit code. Workers are daemonic and end with the
calling process; :meth:`ProcessWorkers.close` (also run when the object is collected) ends them: each is
asked to stop, and one that has not stopped after 5 s (a request in flight) is terminated.
"""

from __future__ import annotations

import logging
import multiprocessing
import signal
import traceback
import weakref
from multiprocessing.connection import Connection
from typing import Any

import torch

logger = logging.getLogger(__name__)

__all__ = ["ProcessWorkers", "WorkerError"]

_JOIN_TIMEOUT_S = 5.0


class WorkerError(RuntimeError):
    """A worker process failed: its exception (with the worker's traceback) or its death."""


def _serve(conn: Connection, server: Any) -> None:
    """A worker's life: one intra-op thread, ``server.setup()``, then requests until ``None`` or EOF.

    Ctrl-C reaches the whole process group; the worker ignores it and leaves it to the calling process,
    which ends the workers when it closes or exits (and a worker whose pipe closes ends itself).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    torch.set_num_threads(1)
    try:
        conn.send(("ready", server.setup()))
    except BaseException:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", traceback.format_exc()))
        return
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):  # the calling process went away
            return
        if request is None:
            return
        try:
            reply = ("ok", server(request))
        except Exception:  # noqa: BLE001 - reported to the parent, which raises it
            reply = ("error", traceback.format_exc())
        try:
            conn.send(reply)
        except (BrokenPipeError, OSError):
            return


def _shutdown(processes: list, conns: list[Connection]) -> None:
    """End the workers: ask, wait a little, then terminate; close the pipes. Safe to run twice."""
    for conn in conns:
        try:
            conn.send(None)
        except (BrokenPipeError, OSError, ValueError):
            pass
    for p in processes:
        p.join(_JOIN_TIMEOUT_S)
        if p.is_alive():
            p.terminate()
            p.join(_JOIN_TIMEOUT_S)
    for conn in conns:
        conn.close()


class ProcessWorkers:
    """``count`` spawned worker processes, each running ``server`` (see the module docstring)."""

    def __init__(self, server: Any, count: int, *, name: str = "worker") -> None:
        if isinstance(count, bool) or not isinstance(count, int) or count < 1:
            raise ValueError(f"count must be a positive integer, got {count!r}")
        if multiprocessing.current_process().daemon:
            raise RuntimeError(
                "worker processes cannot start inside a daemonic process (such as an AsyncVectorEnv worker): "
                "use inference_threads there, or make the batched vector env in the main process"
            )
        ctx = multiprocessing.get_context("spawn")
        self.name = name
        self._processes, self._conns = [], []
        self._busy = [False] * count
        self._finalizer = weakref.finalize(self, _shutdown, self._processes, self._conns)
        for j in range(count):
            parent_end, child_end = ctx.Pipe()
            p = ctx.Process(target=_serve, args=(child_end, server), name=f"{name}-{j}", daemon=True)
            p.start()
            child_end.close()
            self._processes.append(p)
            self._conns.append(parent_end)
        try:
            self.ready = [self._reply(j, "it was ready") for j in range(count)]
        except BaseException:
            self.close()
            raise
        logger.debug("%d %s process(es) ready: pids %s", count, name, self.pids)

    def __len__(self) -> int:
        return len(self._processes)

    @property
    def pids(self) -> tuple[int, ...]:
        return tuple(p.pid for p in self._processes)

    @property
    def closed(self) -> bool:
        return not self._finalizer.alive

    def send(self, j: int, request: Any) -> None:
        """Hand ``request`` to worker ``j`` (which must have answered its previous one)."""
        if self.closed:
            raise RuntimeError(f"the {self.name} processes are closed")
        if self._busy[j]:
            raise RuntimeError(f"{self.name}-{j} has not answered its previous request")
        try:
            self._conns[j].send(request)
        except (BrokenPipeError, OSError) as e:
            raise WorkerError(self._death(j, "a request")) from e
        self._busy[j] = True

    def receive(self, j: int) -> Any:
        """Worker ``j``'s answer to its request (blocks until it comes)."""
        if not self._busy[j]:
            raise RuntimeError(f"{self.name}-{j} has no request to answer")
        self._busy[j] = False
        return self._reply(j, "its answer")

    def _reply(self, j: int, waiting_for: str) -> Any:
        try:
            status, payload = self._conns[j].recv()
        except (EOFError, OSError) as e:
            raise WorkerError(self._death(j, waiting_for)) from e
        if status == "error":
            raise WorkerError(f"{self.name}-{j} failed:\n{payload}")
        return payload

    def _death(self, j: int, waiting_for: str) -> str:
        p = self._processes[j]
        p.join(1.0)
        return f"{self.name}-{j} (pid {p.pid}) died with exit code {p.exitcode} before {waiting_for}"

    def close(self) -> None:
        """End the workers (a request in flight is dropped; see the module docstring). Closing twice is harmless."""
        self._finalizer()
