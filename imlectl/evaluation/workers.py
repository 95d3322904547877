"""Episodes or scenes split over worker processes on one machine (`imlectl eval --workers N`).

Episode i goes to worker i mod N. Each worker is a fresh `spawn` process (torch is unsafe to fork): it runs
the parent's torch threads (threads are per process: a network's float32 sums may round differently at
another count), seeds torch, builds its own planner with the parent's builder, and runs the evaluator on its
episodes. The evaluator does the same warm-up as in one process, and every episode draws only from (seed, i)
through a planner that keeps no state between episodes, so each episode's result is the one a single process
computes. Progress comes back through a queue, batched every PROGRESS_EVERY_S; results come back at the end
and are put in episode order. A worker's exception is raised in the parent (an ImlectlError as it is, any
other as a WorkerError naming the worker); Ctrl-C and every failure terminate the other workers. Workers
ignore SIGINT: the parent alone handles it.
"""

from __future__ import annotations

import contextlib
import pickle
import queue as queue_module
import signal
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from multiprocessing import get_context
from multiprocessing.queues import Queue
from pathlib import Path
from typing import Any

from imlectl.errors import ConfigError, ImlectlError

Progress = Callable[[int], None]
# share(planner, only=indices, progress=advance): the evaluator run on these episodes, their results in order
Share = Callable[..., list[Any]]
PROGRESS_EVERY_S = 0.2  # seconds between a worker's progress messages
POLL_S = 0.5  # seconds the parent waits for a message before checking that its workers are alive


class WorkerError(ImlectlError):
    """An evaluation worker process failed or died."""


def check_workers(workers: int, closed_loop: bool = False) -> None:
    """ConfigError for fewer than one worker, or several with the closed loop (its deadlines are wall-clock)."""
    if workers < 1:
        raise ConfigError(f"`workers` must be >= 1, got {workers}")
    if closed_loop and workers > 1:
        raise ConfigError(
            "`closed_loop` judges every plan against a real-time deadline, which workers sharing the cores would "
            "distort: run it with `workers` 1"
        )


def run_in_workers(
    build: Callable[[], Any], share: Share, count: int, *, workers: int, seed: int, progress: Progress | None = None
) -> list[Any]:
    """Run episodes 0..count-1 on `workers` processes; their results in episode order.

    Each worker sets torch's threads to the caller's (threads are per process), seeds torch with `seed`,
    calls `build()` for its planner and `share(planner, only=its episodes, progress=...)`. `build` and `share`
    must pickle (module-level functions, or partials of them, with plain arguments).
    """
    import torch

    shares = [list(range(rank, count, workers)) for rank in range(min(workers, count))]
    context = get_context("spawn")
    messages: Queue = context.Queue()
    job = (build, share, seed, torch.get_num_threads())
    processes = [
        context.Process(target=_work, args=(rank, job, episodes, messages), daemon=True)
        for rank, episodes in enumerate(shares)
    ]
    results: dict[int, list[Any]] = {}
    silent: set[int] = set()  # workers found exited without their results at the last empty poll
    try:
        with _sigint_ignored():  # the spawned interpreters inherit the ignored SIGINT from their start on
            for process in processes:
                process.start()
        while len(results) < len(processes):
            try:
                kind, rank, payload = pickle.loads(messages.get(timeout=POLL_S))
            except queue_module.Empty:
                silent = _check_alive(processes, results, silent, workers)
                continue
            if kind == "progress" and progress is not None:
                progress(payload)
            elif kind == "done":
                results[rank] = payload
            elif kind == "error":
                if isinstance(payload, ImlectlError):
                    raise payload
                raise WorkerError(f"evaluation worker {rank + 1} of {workers} failed: {payload}")
    finally:
        for index, process in enumerate(processes):
            if index not in results and process.is_alive():
                process.terminate()
        for process in processes:
            if process.pid is not None:
                process.join()
    merged: list[Any] = [None] * count
    for rank, episodes in enumerate(shares):
        for episode, result in zip(episodes, results[rank], strict=True):
            merged[episode] = result
    return merged


def _check_alive(processes: list[Any], results: dict[int, list[Any]], silent: set[int], workers: int) -> set[int]:
    """WorkerError for a worker that died (killed, out of memory), or exited without results at two empty polls
    in a row (what it sent before it exited is already in the pipe); returns the workers exited without results."""
    exited = {rank for rank, process in enumerate(processes) if rank not in results and not process.is_alive()}
    for rank in sorted(exited):
        code = processes[rank].exitcode
        if code != 0:
            hint = " (killed: out of memory?)" if code == -signal.SIGKILL else ""
            raise WorkerError(f"evaluation worker {rank + 1} of {workers} died with exit code {code}{hint}")
        if rank in silent:
            raise WorkerError(f"evaluation worker {rank + 1} of {workers} exited without sending its results")
    return exited


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored for the block (only the main thread may set handlers; elsewhere nothing changes)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def _work(rank: int, job: tuple[Callable[[], Any], Share, int, int], episodes: list[int], messages: Queue) -> None:
    """A worker process: build the planner, run `episodes`, send progress, then the results or the error."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    build, share, seed, threads = job
    pending, sent = 0, time.monotonic()

    def send(kind: str, payload: Any) -> None:  # pickled here: the queue's own pickling fails out of sight
        messages.put(pickle.dumps((kind, rank, payload)))

    def advance(n: int = 1) -> None:
        nonlocal pending, sent
        pending += n
        if time.monotonic() - sent >= PROGRESS_EVERY_S:
            send("progress", pending)
            pending, sent = 0, time.monotonic()

    try:
        import torch

        from imlectl.allocator import keep_freed_memory

        keep_freed_memory()  # as `configure_compute` does in the parent
        torch.set_num_threads(threads)
        torch.manual_seed(seed)
        results = share(build(), only=episodes, progress=advance)
        if pending:
            send("progress", pending)
        send("done", results)
    except Exception as exc:  # an ImlectlError goes back as it is, any other as one line: the parent raises it
        try:
            send("error", exc if isinstance(exc, ImlectlError) else _describe(exc))
        except Exception:  # an error that does not pickle
            send("error", _describe(exc))


def _describe(exc: BaseException) -> str:
    """`Type: message (file:line)`, the line where it was raised."""
    frames = traceback.extract_tb(exc.__traceback__)
    where = f" ({Path(frames[-1].filename).name}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {exc}{where}"
