"""Many photos at once: batch jobs (:mod:`core.annotate.batch`) on worker processes of
this machine (``concurrent.futures.ProcessPoolExecutor``) or of a Dask cluster
(``distributed``'s ``concurrent.futures`` executor), results written by this process as
they come.

One writer: workers never open the session; each result is stored here in its own
transaction (:meth:`core.annotate.session.Session.store_result`), so a SIGKILL of this
process loses only the photos in flight, and ``--only-todo`` resumes. A result for a
photo another process changed meanwhile (``session import-keypoints`` while ``session
solve`` runs) is not stored over the change: the photo is queued again with its new
constraints (:data:`REQUEUE` times at most). At most ``2 x workers`` jobs are queued at
a time (a 100,000-photo session is not read into memory), and a local pool that loses
a worker (killed, out of memory) is restarted with the photos it held. On a cluster a
task holds up to :data:`CLUSTER_CHUNK` photos (fewer towards the end), at most four
tasks a worker thread are queued, and the scheduler reschedules a dead worker's tasks
elsewhere itself.
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field

from core.annotate.batch import PhotoJob, PhotoResult

#: Times a photo changed by another process while its job ran is queued again.
REQUEUE = 2
#: Times a local pool that lost a worker is restarted.
POOL_RESTARTS = 3


def default_workers() -> int:
    """The cores this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


@dataclass
class BatchReport:
    done: int = 0
    failed: dict[int, str] = field(default_factory=dict)  # item index -> message
    stale: list[int] = field(default_factory=list)  # changed by another process each try
    gone: list[int] = field(default_factory=list)  # removed from the session meanwhile
    interrupted: bool = False
    restarts: int = 0
    seconds: float = 0.0


def _watch_parent(parent: int) -> None:
    """Exit when the process that started this worker is gone (killed: nobody would
    read the results)."""
    while True:
        if os.getppid() != parent:
            os.kill(os.getpid(), signal.SIGKILL)
        time.sleep(1.0)


#: Each worker computes on one thread: N workers on N cores, not N x N threads.
ONE_THREAD = {
    v: "1"
    for v in ("NUMBA_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
}


def _init_worker(parent: int, warm: Callable | None, settings) -> None:
    os.environ.update(ONE_THREAD)  # before numpy and numba load here
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the writer's to handle
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    if warm is not None:
        warm(settings)


class _LocalPool:
    """A process pool that is rebuilt when it loses a worker."""

    def __init__(self, workers: int, warm, settings) -> None:
        self.args = (workers, warm, settings)
        self.ex = self._make()

    def _make(self):
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        workers, warm, settings = self.args
        return ProcessPoolExecutor(
            max_workers=workers,
            mp_context=multiprocessing.get_context("spawn"),  # no forked locks or threads
            initializer=_init_worker,
            initargs=(os.getpid(), warm, settings),
        )

    def submit(self, fn, *args) -> Future:
        return self.ex.submit(fn, *args)

    def restart(self) -> None:
        self.ex.shutdown(wait=False, cancel_futures=True)
        self.ex = self._make()

    def close(self, now: bool) -> None:
        import multiprocessing

        self.ex.shutdown(wait=not now, cancel_futures=True)
        if now:  # Ctrl-C: the jobs in flight are dropped (their photos stay to do)
            for p in multiprocessing.active_children():
                p.terminate()


class _InlinePool:
    """One worker: this process itself (no pool to start; the solver stays warm here)."""

    def submit(self, fn, *args) -> Future:
        f: Future = Future()
        f.set_result(fn(*args))  # KeyboardInterrupt goes up to the writer's loop
        return f

    def restart(self) -> None:
        pass

    def close(self, now: bool) -> None:
        pass


class _ClusterPool:
    """A Dask cluster the user runs (``dask-scheduler`` / ``dask-worker``)."""

    def __init__(self, address: str, timeout: float = 30.0) -> None:
        from core.annotate.cluster import connect

        self.client = connect(address, timeout)
        self.ex = self.client.get_executor(pure=False)
        self._slots: int | None = None

    def submit(self, fn, *args) -> Future:
        return self.ex.submit(fn, *args)

    def slots(self) -> int:
        """The cluster's worker threads (at least 1), asked once."""
        if self._slots is None:
            try:
                self._slots = max(1, sum(self.client.nthreads().values()))
            except Exception:  # an old scheduler, a worker gone meanwhile: guess small
                self._slots = 1
        return self._slots

    def restart(self) -> None:  # the scheduler reschedules a dead worker's tasks itself
        pass

    def close(self, now: bool) -> None:
        try:
            self.ex.shutdown(wait=False)
        finally:
            self.client.close()


def run_batch(
    session,
    indices: Iterable[int],
    work: Callable[[PhotoJob, object], PhotoResult],
    settings,
    store: Callable[[object, int, PhotoResult], bool],
    workers: int | None = None,
    cluster: str | None = None,
    warm: Callable | None = None,
    with_bytes: bool = False,
    on_result: Callable[[PhotoResult | None], None] | None = None,
) -> BatchReport:
    """Run ``work(job, settings)`` on the items ``indices`` of ``session``: on
    ``workers`` local processes (each warmed by ``warm(settings)``), or on the Dask
    cluster at ``cluster``. Each result is stored by ``store(session, index, result)``
    (False: the photo changed since its job was made: it is queued again).
    ``on_result`` hears each finished photo (``None`` for one that failed or was
    dropped). One worker is this process itself. Ctrl-C stops: the photos in flight stay to do; ``interrupted`` says so."""
    from core.annotate.batch import jobs_of

    t0 = time.perf_counter()
    rep = BatchReport()
    n = workers or default_workers()
    chunked = bool(cluster)  # a cluster's tasks hold several photos (run_chunk)
    if cluster:
        pool = _ClusterPool(cluster)
        window = max(64, 4 * CLUSTER_CHUNK * pool.slots())
    elif n == 1:
        pool, window = _InlinePool(), 1  # each result written before the next job
    else:
        pool, window = _LocalPool(n, warm, settings), 2 * n
    order = list(indices)
    todo: Iterator[int] = iter(order)
    left = [len(order)]  # photos not yet handed out (the retried ones apart)

    def chunk() -> int:
        """Photos in the next task: up to CLUSTER_CHUNK while many are left, fewer
        towards the end so that no worker idles while another finishes a long task."""
        if not chunked:
            return 1
        return max(1, min(CLUSTER_CHUNK, (left[0] + len(retry)) // (4 * pool.slots())))

    retry: list[PhotoJob] = []
    tries: dict[int, int] = {}
    pending: dict[Future, list[PhotoJob]] = {}

    def next_job() -> PhotoJob | None:
        if retry:
            return retry.pop()
        for i in todo:
            left[0] -= 1
            return jobs_of(session, [i], with_bytes)[0]
        return None

    def fill() -> None:
        while sum(map(len, pending.values())) < window:
            jobs: list[PhotoJob] = []
            size = chunk()
            while len(jobs) < size and (job := next_job()) is not None:
                jobs.append(job)
            if not jobs:
                return
            if chunked:
                pending[pool.submit(run_chunk, work, jobs, settings)] = jobs
            else:
                pending[pool.submit(work, jobs[0], settings)] = jobs

    def again(job: PhotoJob) -> bool:
        """Queue ``job`` again from the item as it is now; False when it is gone."""
        i = session.index_of_key(job.key)
        if i is None:
            return False
        retry.append(jobs_of(session, [i], with_bytes)[0])
        return True

    try:
        fill()
        while pending:
            done, _ = wait(list(pending), timeout=1.0, return_when=FIRST_COMPLETED)
            broken = False
            for f in done:
                jobs = pending.pop(f)
                try:
                    got = f.result()
                    results = got if chunked else [got]
                except BrokenProcessPool:
                    broken = True
                    retry.extend(jobs)
                    continue
                except Exception as exc:  # the job died where it ran (cluster: KilledWorker)
                    results = [_failed(job, exc) for job in jobs]
                for job, res in zip(jobs, results, strict=True):
                    _write(session, job, res, store, rep, tries, again, on_result)
            if broken:  # a local worker died: its photos (and those queued) go to a new pool
                if rep.restarts >= POOL_RESTARTS:
                    raise RuntimeError(f"the worker processes died {rep.restarts + 1} times")
                retry.extend(j for jobs in pending.values() for j in jobs)
                pending.clear()
                pool.restart()
                rep.restarts += 1
            fill()
    except KeyboardInterrupt:
        rep.interrupted = True
        pool.close(now=True)
    else:
        pool.close(now=False)
    rep.seconds = time.perf_counter() - t0
    return rep


#: Photos a cluster task solves one after another, at most: each task costs the
#: client, the scheduler and the worker a few milliseconds besides its work, a large
#: share of a 0.1 s photo on a 2-core machine that runs all three (docs/sessions.md).
CLUSTER_CHUNK = 16


def run_chunk(work, jobs: list[PhotoJob], settings) -> list[PhotoResult]:
    """``work`` on each of ``jobs`` in turn (one cluster task); a photo whose work
    raised gets its error, as a job of its own would."""
    out = []
    for job in jobs:
        try:
            out.append(work(job, settings))
        except Exception as exc:
            out.append(_failed(job, exc))
    return out


def _failed(job: PhotoJob, exc: BaseException) -> PhotoResult:
    return PhotoResult(job.key, job.index, job.rev, error=f"{type(exc).__name__}: {exc}")


def _write(session, job, res, store, rep, tries, again, on_result) -> None:
    from core.errors import PosetraceError

    i = session.index_of_key(res.key)
    if i is None:
        rep.gone.append(job.index)
        _tell(on_result, None)
        return
    if not res.ok:
        rep.failed[i] = res.error
        _tell(on_result, None)
        return
    try:
        ok = store(session, i, res)
    except PosetraceError as exc:
        rep.failed[i] = str(exc)
        _tell(on_result, None)
        return
    if ok:
        rep.done += 1
        _tell(on_result, res)
        return
    tries[res.key] = tries.get(res.key, 0) + 1
    if tries[res.key] > REQUEUE or not again(job):
        rep.stale.append(i)
        _tell(on_result, None)


def _tell(on_result, res) -> None:
    if on_result is not None:
        on_result(res)


class Progress:
    """Photos done, rate and time left: a bar on a terminal, else a line every
    ``every`` seconds (logs of a long run)."""

    def __init__(self, total: int, desc: str, every: float = 10.0) -> None:
        self.total, self.desc, self.every = total, desc, every
        self.n = 0
        self.t0 = self.last = time.perf_counter()
        self.bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="photo", file=sys.stderr)

    def update(self, k: int = 1) -> None:
        self.n += k
        if self.bar is not None:
            self.bar.update(k)
            return
        now = time.perf_counter()
        if now - self.last >= self.every or self.n == self.total:
            self.last = now
            print(f"{self.desc}: {self.line()}", file=sys.stderr, flush=True)

    def line(self) -> str:
        dt = time.perf_counter() - self.t0
        rate = self.n / dt if dt > 0 else 0.0
        left = (self.total - self.n) / rate if rate > 0 else float("inf")
        eta = "?" if left == float("inf") else time.strftime("%H:%M:%S", time.gmtime(left))
        return f"{self.n}/{self.total} photos, {rate:.2f}/s, ETA {eta}"

    def write(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.write(msg, file=sys.stderr)
        else:
            print(msg, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
