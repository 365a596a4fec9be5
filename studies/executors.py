"""Where chunks run: in this process, on a local Dask cluster the runner starts and closes, or on
a running Dask scheduler, with retries of crashing chunks and the progress line.
"""

from __future__ import annotations

import itertools
import logging
import os
import sys
import time
import uuid
from collections import deque

from seatwin.assembly.evaluation import StudyError
from tqdm import tqdm

from .workers import _evaluate_chunk

__all__ = [
    "local_cluster",
]

#: chunks per worker below which the executor keeps one queue instead of a segment per worker
#: (the W8L50DF trust study's steps have one chunk per load, four: in two segments of two its
#: valve-leak steps A1 and A2 took 56 and 79 s, the slow part-load chunks together on one
#: worker, against 19 and 51 s from one queue; the dataset's cases have about 115 chunks)
SEGMENT_MIN_CHUNKS = 4
#: how often [s] the executor looks for workers that left (their chunks are submitted again
#: without a restriction) or joined (they take chunks too) while no chunk finishes
WORKER_CHECK_S = 2.0


# --------------------------------------------------------------------------------------------
# Progress
# --------------------------------------------------------------------------------------------


class _Progress:
    """Progress of a study on stderr through tqdm: points done, rate, time left, points not
    converged (refreshed every 0.25 s on a terminal, every 10 s in a log file)."""

    def __init__(self, total: int, done: int, enabled: bool, stream=None):
        stream = stream or sys.stderr
        tty = bool(getattr(stream, "isatty", lambda: False)())
        self.enabled = enabled
        self.failed = 0
        self.bar = tqdm(
            total=total,
            initial=done,
            desc="study",
            unit="point",
            file=stream,
            disable=not enabled,
            mininterval=0.25 if tty else 10.0,
            dynamic_ncols=tty,
            ascii=not tty,
        )
        self.bar.set_postfix_str("0 not converged", refresh=False)

    def add(self, n: int, failed: int) -> None:
        if failed:
            self.failed += failed
            self.bar.set_postfix_str(f"{self.failed} not converged", refresh=False)
        self.bar.update(n)

    def note(self, text: str) -> None:
        if self.enabled:
            self.bar.write(f"study: {text}", file=self.bar.fp)

    def close(self) -> None:
        self.bar.close()


# --------------------------------------------------------------------------------------------
# Executors
# --------------------------------------------------------------------------------------------


class _InProcess:
    name = "in-process"

    def __init__(self):
        self.address = None
        self.n_workers = 0

    def run(self, tasks, retries, on_done):
        for k, args in tasks:
            exc = None
            for _ in range(retries + 1):
                try:
                    res = _evaluate_chunk(*args)
                    exc = None
                    break
                except Exception as e:  # a crashing chunk is retried, then recorded as failed
                    exc = e
            if exc is None:
                on_done(k, res, None)
            else:
                on_done(k, None, f"chunk failed after {retries + 1} attempt(s): {_exc_text(exc)}")

    def close(self):
        pass


def local_cluster(workers: int):
    """A Dask ``LocalCluster`` of ``workers`` single-threaded worker processes on 127.0.0.1 and
    its ``Client``: ``(cluster, client)``; close both when done. No dashboard: the scheduler's
    small HTTP server (health, metrics) goes to a free loopback port instead of 8787, which
    another cluster may hold.

    Each worker's mapped evaluations get cores // workers threads (``SEATWIN_MAP_THREADS``,
    unless set): two workers on two cores each with two threads ran a dataset sample 17 %
    slower and its anchors 15 % slower than with one (W8L50DF, DG3 at 75 %, two processes side
    by side: ``benchmarks/bench_dataset_samples.py``, docs/scenarios.md)."""
    from distributed import Client, LocalCluster

    threads = os.environ.get("SEATWIN_MAP_THREADS") or str(max(1, (os.cpu_count() or 1) // workers))
    cluster = LocalCluster(
        env={"SEATWIN_MAP_THREADS": threads},
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        silence_logs=logging.ERROR,
    )
    return cluster, Client(cluster)


class _Dask:
    def __init__(self, workers: int | None, scheduler):
        from distributed import Client

        self.cluster = None
        self.own_client = True
        if scheduler is not None:
            if isinstance(scheduler, Client):
                self.client, self.own_client = scheduler, False
            else:
                try:
                    self.client = Client(scheduler, timeout="20s")
                except OSError as exc:
                    raise StudyError(
                        f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}; check the "
                        "address (tcp://host:port) and that the scheduler is running"
                    ) from exc
            self.name = "scheduler"
        else:
            self.cluster, self.client = local_cluster(workers)
            self.name = "local-cluster"
        self.address = self.client.scheduler.address
        self.n_workers = len(self.client.scheduler_info(n_workers=-1).get("workers", {}))

    def run(self, tasks, retries, on_done):
        """Evaluate all chunks; chunks whose workers died are run again alone at the end.

        When a worker dies, Dask counts a failure against every task assigned to it, also the
        ones only queued behind the crashing chunk; so a chunk given up with ``KilledWorker`` is
        not necessarily guilty.  Those chunks are submitted again one at a time after the rest
        (a quarantine), and only a chunk that still kills its worker when running alone is
        recorded as failed.
        """
        token = uuid.uuid4().hex[:8]
        args_of = dict(tasks)
        killed = self._run_batch(list(args_of.items()), retries, on_done, token, True)
        for k in killed:
            self._run_batch([(k, args_of[k])], retries, on_done, f"{token}-alone", False)

    def _workers(self) -> list[str]:
        return sorted(self.client.scheduler_info(n_workers=-1).get("workers", {}))

    def _run_batch(self, tasks, retries, on_done, token, defer_killed) -> list[int]:
        """Run ``tasks`` [(chunk, args)], keeping neighbouring chunks on one worker.

        The chunks are cut into one contiguous segment per worker present at the start, and
        one chunk per worker is in flight: a worker whose chunk finished gets the next chunk of
        its own segment (the segment of the first chunk it ran), and a worker whose segment is
        done, or that joined later, the last chunk of the longest segment left. So a segment's
        chunks run one after the other on one worker (a model that warm-starts, such as the
        dataset evaluator with its anchor points, solves what a segment's points share once,
        on that worker, instead of once on every worker) and no worker waits while chunks are
        left. A chunk goes to its worker by a loose restriction (the scheduler may run it
        elsewhere); Dask leaves a task restricted to workers that have all died unscheduled
        even when loose, so the chunks of a worker that left are submitted again without one
        (:data:`WORKER_CHECK_S`). With fewer than :data:`SEGMENT_MIN_CHUNKS` chunks per worker
        there is one queue instead, taken in order by whichever worker is free. Where a chunk
        runs never changes what it computes.
        """
        from distributed import as_completed

        tasks = list(tasks)
        alive = self._workers()
        n, in_flight = len(tasks), max(1, len(alive))  # one chunk per worker at the start
        # few chunks: one queue, every worker takes the next (the same granularity, and a slow
        # chunk does not leave its segment's neighbour waiting behind it)
        one_queue = not alive or n < SEGMENT_MIN_CHUNKS * in_flight
        w = 1 if one_queue else in_flight
        segments = [deque(tasks[i * n // w : (i + 1) * n // w]) for i in range(w)]
        home: dict[str, int] = {}  # worker address -> its segment
        futures = {}  # future -> (chunk, args, segment, worker it was given to)
        done = as_completed([], with_results=True, raise_errors=False)
        attempt = itertools.count(1)

        def take(worker):
            i = home.get(worker)
            if i is not None and segments[i]:
                return segments[i].popleft(), i
            if one_queue:  # in order
                return (segments[0].popleft(), 0) if segments[0] else (None, None)
            j = max(range(len(segments)), key=lambda s: len(segments[s]))
            return (segments[j].pop(), j) if segments[j] else (None, None)

        def submit(item, i, worker, again=False) -> None:
            k, args = item
            where = {} if worker is None else {"workers": [worker], "allow_other_workers": True}
            suffix = f"-again{next(attempt)}" if again else ""
            fut = self.client.submit(
                _evaluate_chunk,
                *args,
                key=f"seatwin-study-{token}-chunk-{k}{suffix}",
                retries=retries,
                pure=False,
                **where,
            )
            futures[fut] = (k, args, i, worker)
            done.add(fut)

        if not one_queue:
            for i, (seg, worker) in enumerate(zip(segments, alive, strict=False)):
                if seg:
                    home[worker] = i
                    submit(seg.popleft(), i, worker)
        else:  # one queue: a chunk per worker in flight, each to whichever worker is free
            for _ in range(in_flight):
                item, j = take(None)
                if item is not None:
                    submit(item, j, None)
        killed = []
        replaced = set()
        last_check = time.monotonic()
        try:
            while futures:
                if not done.has_ready():
                    time.sleep(0.02)
                    if time.monotonic() - last_check >= WORKER_CHECK_S:
                        last_check = time.monotonic()
                        now = set(self._workers())
                        for fut, (k, args, i, worker) in list(futures.items()):
                            if worker is not None and worker not in now and not fut.done():
                                # restricted to a worker that left: again, unrestricted
                                del futures[fut]
                                replaced.add(fut.key)
                                self.client.cancel([fut])
                                submit((k, args), i, None, again=True)
                        want = max(1, len(now)) if any(segments) else 0
                        while len(futures) < want:  # workers that joined take chunks too
                            item, j = take(None)
                            if item is None:
                                break
                            submit(item, j, None)
                    continue
                for fut, res in done.next_batch(block=False):
                    if fut.key in replaced:
                        continue
                    k, args, i, worker = futures.pop(fut)
                    ran_on = next(iter(self.client.who_has([fut]).get(fut.key, ())), None)
                    if fut.status == "finished":
                        on_done(k, res, None)
                    elif fut.status == "error":
                        exc = res if isinstance(res, BaseException) else fut.exception()
                        if type(exc).__name__ == "KilledWorker":
                            if defer_killed:
                                killed.append(k)
                            else:
                                msg = (
                                    "chunk lost: the worker process evaluating it died each "
                                    "time it was tried, also when run alone (crash or out of "
                                    f"memory): {exc}"
                                )
                                on_done(k, None, msg)
                        else:
                            msg = f"chunk failed after {retries + 1} attempt(s): {_exc_text(exc)}"
                            on_done(k, None, msg)
                    else:
                        raise StudyError(
                            f"chunk {k} was {fut.status} (lost connection to the Dask "
                            "scheduler?); finished chunks are kept: run the same command again "
                            "to resume"
                        )
                    fut.release()
                    # (a worker that joined later has no segment: it takes from the longest's end)
                    nxt = ran_on if ran_on is not None else worker
                    item, j = take(nxt)
                    if item is not None:
                        submit(item, j, nxt)
        finally:
            if futures:
                self.client.cancel(list(futures))
        return sorted(killed)

    def close(self):
        if self.own_client:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _exc_text(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"
