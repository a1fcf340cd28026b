"""The solver process (``python -m app.workers.search_process``; started by
:class:`app.workers.search_worker.SearchWorker`, no Qt here): the window runs one for the
thorough searches and one for the solves of a drag.

Reads, on stdin, the character and the prior once, then says ``("ready", None)``
once its solver is compiled; then reads requests (:class:`core.annotate.background.SearchRequest`:
a search; :class:`core.annotate.background.DragRequest`: one mouse move's warm solve) and writes
one reply per request on stdout: ``("ok", SolveResult)`` or ``("error", message)``.
Messages are pickles between two posetrace processes of the same install (never
files), each preceded by its length (8 bytes, little endian).
"""

from __future__ import annotations

import pickle
import struct
import sys
from typing import Any, BinaryIO


def read_message(f: BinaryIO) -> Any:
    head = f.read(8)
    if len(head) < 8:
        raise EOFError
    (n,) = struct.unpack("<Q", head)
    data = f.read(n)
    if len(data) < n:
        raise EOFError
    return pickle.loads(data)


def write_message(f: BinaryIO, obj: Any) -> None:
    data = pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL)
    f.write(struct.pack("<Q", len(data)) + data)
    f.flush()


def main() -> int:
    from core.annotate.background import DragRequest, drag_solve, search
    from core.solve.solver import Solver

    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing else may write into the reply channel
    try:
        ch, prior = read_message(inp)
        Solver(ch, prior)  # compiles (or loads) the kernels before saying ready
        write_message(out, ("ready", None))
        while True:
            request = read_message(inp)
            try:
                if isinstance(request, DragRequest):
                    reply = ("ok", drag_solve(ch, prior, request))
                else:
                    reply = ("ok", search(ch, prior, request))
            except Exception as exc:  # reported to the window, the process goes on
                reply = ("error", f"{type(exc).__name__}: {exc}")
            write_message(out, reply)
    except (EOFError, BrokenPipeError, KeyboardInterrupt):
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
