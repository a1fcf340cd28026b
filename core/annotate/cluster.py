"""A Dask cluster for batch jobs (``posetrace session solve|detect --cluster ADDRESS``).

The cluster is the user's: a ``dask-scheduler`` and ``dask-worker`` processes started by
hand or by any Dask deployment (docs/sessions.md shows how), each worker with posetrace
installed. Only jobs and results travel (:mod:`core.annotate.batch`: a photo's
constraint set, and its bytes for detection); the session stays with the client. The
scheduler reschedules the tasks of a worker that dies on the others
(``distributed.scheduler.allowed-failures`` times, 3 by default).
"""

from __future__ import annotations

from core.errors import SessionError

PACKAGE = "distributed>=2024.1"


def connect(address: str, timeout: float = 30.0):
    """A ``distributed.Client`` of the scheduler at ``address`` (``tcp://host:8786``);
    :class:`SessionError` saying what to do when it cannot be had."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise SessionError(
            f"--cluster needs Dask distributed: pip install '{PACKAGE}' "
            f"(or posetrace's extra: pip install -e '.[cluster]') ({exc})"
        ) from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SessionError(
            f"cannot reach the Dask scheduler at {address!r}: {exc} "
            "(start one with dask-scheduler, see docs/sessions.md)"
        ) from None
