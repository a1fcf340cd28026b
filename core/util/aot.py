"""numba kernels compiled ahead of time, so a short process need not load numba.

A ``posetrace solve`` of one photo spends 0.15 s solving; importing numba costs it
0.3 s more, loading the cached kernels through numba's dispatchers 0.27 s, and the
interpreter's teardown of numba's compiler another 0.3 s (docs/sessions.md,
``posetrace bench startup``). The kernels a single-pose solve calls are plain
functions of arrays, so :class:`Kernels` compiles them once with ``numba.pycc`` into
a small extension module in the kernels' cache folder and loads that (0.4 ms,
no numba) from then on. The library's name carries a hash of the kernel source, the
signatures, numpy's and Python's versions and the processor's instruction set (it is
built for this machine's): an edited kernel is compiled again, never run stale. Where it cannot be built (no C compiler, ``POSETRACE_AOT=0``), or for a
kernel not exported (the parallel ``fk_batch``), the numba dispatcher is used as
before: the same function, compiled just in time.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.machinery
import importlib.util
import os
import sys
import tempfile
from collections.abc import Callable, Mapping
from pathlib import Path
from types import ModuleType
from typing import Any

from core.util.numba_cache import kernel_cache_folder

#: Set to 0 to use numba's just-in-time kernels only (a debugging switch).
ENV_SWITCH = "POSETRACE_AOT"


class Kernels:
    """The kernels of one numba module, each from the ahead-of-time library when it
    can be had, else from the module itself (imported only then).

    ``source``: the kernel module's file (hashed into the library's name);
    ``jit``: imports and returns that module; ``exports``: the functions to compile
    ahead of time and their numba signatures."""

    def __init__(
        self, source: Path, jit: Callable[[], ModuleType], exports: Mapping[str, str]
    ) -> None:
        self.source = Path(source)
        self.jit = jit
        self.exports = dict(exports)
        self._library: ModuleType | None | bool = False  # False: not looked for yet
        self.failure: str | None = None  # why the library is not used, when it is not

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or "exports" not in self.__dict__:
            raise AttributeError(name)
        lib = self.library() if name in self.exports else None
        fn = getattr(lib if lib is not None else self.jit(), name)
        setattr(self, name, fn)  # looked up once
        return fn

    # -- the library ------------------------------------------------------------------

    def name(self) -> str:
        """The library's module name: the kernel module's, with the hash of what the
        compiled code depends on."""
        import numpy as np

        h = hashlib.sha256(self.source.read_bytes())
        h.update(repr(sorted(self.exports.items())).encode())
        h.update(f"{np.__version__} {sys.version} {sys.platform} {_cpu()}".encode())
        return f"{self.source.stem.lstrip('_')}_aot_{h.hexdigest()[:16]}"

    def path(self, name: str | None = None) -> Path:
        """The library's file (``name``: :meth:`name`, when already at hand)."""
        suffix = importlib.machinery.EXTENSION_SUFFIXES[0]
        return Path(kernel_cache_folder(self.source)) / ((name or self.name()) + suffix)

    def library(self) -> ModuleType | None:
        """The loaded library, built first if there is none; None where it cannot be
        (:attr:`failure` says why)."""
        if self._library is False:
            self._library = self._load_or_build()
        return self._library  # type: ignore[return-value]

    def _load_or_build(self) -> ModuleType | None:
        if os.environ.get(ENV_SWITCH, "1") == "0":
            self.failure = f"{ENV_SWITCH}=0"
            return None
        name = self.name()  # the source and the CPU's flags read once
        path = self.path(name)
        failed = path.with_suffix(".failed")
        if not path.exists():
            if failed.exists():
                self.failure = failed.read_text(errors="replace").strip() or "build failed"
                return None
            try:
                with _locked(path.with_suffix(".lock")):
                    if not path.exists():  # another process may have built it meanwhile
                        self._build(name, path)
            except Exception as exc:  # no compiler, a numba without pycc, a full disk
                self.failure = f"{type(exc).__name__}: {exc}"
                with contextlib.suppress(OSError):
                    failed.write_text(self.failure + "\n")
                return None
        try:
            spec = importlib.util.spec_from_file_location(name, path)
            mod = importlib.util.module_from_spec(spec)  # type: ignore[arg-type]
            spec.loader.exec_module(mod)  # type: ignore[union-attr]
        except (ImportError, OSError) as exc:  # a truncated or foreign file
            self.failure = f"{path}: {exc}"
            return None
        return mod

    def _build(self, name: str, path: Path) -> None:
        """Compile the exported kernels with numba.pycc into the module ``name`` at
        ``path`` (atomically: a reader sees the whole library or none)."""
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # pycc's pending deprecation notice
            from numba.pycc import CC

        jit = self.jit()
        with tempfile.TemporaryDirectory(dir=path.parent, prefix=".aot-") as tmp:
            cc = CC(name)
            cc.output_dir = tmp
            cc.verbose = False
            cc.target_cpu = "host"  # this machine's (the name's hash has its CPU flags)
            for fname, sig in self.exports.items():
                cc.export(fname, sig)(getattr(jit, fname).py_func)
            with open(os.devnull, "w") as null, contextlib.redirect_stdout(null):
                cc.compile()
            built = Path(tmp) / path.name
            if not built.exists():
                raise RuntimeError(f"numba.pycc wrote no {path.name}")
            os.replace(built, path)


def _cpu() -> str:
    """What the library's machine code was compiled for: the processor's instruction
    set extensions (the library is built for this machine's, as numba's own kernels
    are; a cache folder shared with another machine gets its own library)."""
    import platform

    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text(errors="replace").splitlines():
            if line.startswith(("flags", "Features")):
                return hashlib.sha256(line.encode()).hexdigest()[:12]
    return f"{platform.machine()} {platform.processor()}"


@contextlib.contextmanager
def _locked(lock: Path):
    """One process at a time builds a library (batch workers start together)."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not Unix: builds may race, each atomic
        yield
        return
    with open(lock, "a+") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)
