"""A CasADi function of one dense vector evaluated as compiled C on preallocated arrays.

:class:`DenseFunction` wraps a ``casadi.Function`` with one dense input ``z`` and one
dense output ``out``. Where a C compiler is found it generates the function's C code
(``casadi.CodeGenerator``), compiles it into a shared library and calls it through
``ctypes`` on the wrapper's own arrays (``z`` and ``out`` never move, so a call passes
fixed pointers: no conversion, no allocation). Libraries are cached under the user's
cache directory (``$ANIMTOOL_CACHE_DIR``, else ``$XDG_CACHE_HOME/animtool``, else
``~/.cache/animtool``), keyed by a hash of the function's serialisation, the CasADi
version and the compile command, so a later construction of the same function, in this
process or another, loads it without compiling.

A function not yet in the cache is compiled by a detached compiler process (a QP's data
takes 5-15 s), and calls go through CasADi's own evaluator until the library is there;
the compile finishes even when this process ends first, so the next run finds it. Both
paths do the same floating-point operations in the same order (plain IEEE arithmetic:
no fast-math, no fused multiply-add), so the numbers do not depend on which one ran.
Without a compiler, or on any error while compiling or loading, the CasADi evaluator
stays in use; that fallback is silent except with ``animtool -v``.
``ANIMTOOL_NO_COMPILE=1`` forces the fallback.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

CFLAGS = ("-O1", "-fPIC", "-shared", "-ffp-contract=off")
"""Compile flags: -O1 compiles a 1000-parameter QP's data in a few seconds and runs it
within 10 % of -O3 (straight-line arithmetic, nothing to vectorise); no contraction of
``a * b + c`` into one rounding, so the results equal CasADi's evaluator's."""

STALE_LOCK_S = 300.0
"""A compile lock older than this [s] is taken to be left by a compile that died (one
compile takes 5-15 s alone, a few times that on a loaded machine)."""

POLL_EVERY = 32
"""Calls between two looks at a pending compile (a look is one ``waitpid`` or ``stat``)."""

_LOADED: dict[str, ctypes.CDLL] = {}
"""Libraries loaded in this process, by cache key (a library is loaded once)."""

COMPILES: list[str] = []
"""The cache keys this process started compiling (so a caller can tell a cache hit)."""


def cache_dir() -> Path:
    """Where compiled libraries are kept (created on first use)."""
    env = os.environ.get("ANIMTOOL_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "animtool"


def compiler() -> str | None:
    """The C compiler: ``$CC``, else ``cc`` or ``gcc`` on the PATH (None when absent)."""
    cc = os.environ.get("CC")
    if cc and shutil.which(cc):
        return shutil.which(cc)
    for name in ("cc", "gcc"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _say(msg: str) -> None:
    """A diagnostic on stderr with ``animtool -v`` (silent otherwise, and silent when
    the package is used as a library)."""
    cli = sys.modules.get("animtool.cli")
    state = getattr(cli, "STATE", None)
    if state is not None and getattr(state, "verbose", 0) and not getattr(state, "quiet", False):
        print(f"animtool: {msg}", file=sys.stderr)


class DenseFunction:
    """``out = fun(z)`` for a CasADi function of one dense column input and one dense
    column output, on this object's arrays ``z`` (fill it) and ``out`` (read it).

    Args:
        fun: the function (one input, one output, both dense), or with ``spec``, a
            callable that builds it (called only when the function itself is needed: to
            compile it or to evaluate it without a library).
        compile: use the compiled path when it is (or becomes) available.
        spec: (name, n_in, n_out, identity bytes) of a lazily built ``fun``: the cache key
            is the hash of the identity, which must determine the function (e.g. the
            serialised expressions it is derived from and the derivation's source).
    Attributes:
        key: the cache key (hash) of the function; path: its library in the cache.
    """

    def __init__(self, fun, compile: bool = True, spec: tuple[str, int, int, bytes] | None = None):
        import casadi as ca

        if spec is None:
            self._fun = fun
            self._build = None
            self.name = fun.name()
            self._check(fun)
            self.n_in, self.n_out = int(fun.nnz_in(0)), int(fun.nnz_out(0))
            identity = fun.serialize().encode()
        else:
            self._fun = None
            self._build = fun
            self.name, self.n_in, self.n_out, identity = spec
        self.z = np.zeros(self.n_in)
        self.out = np.zeros(self.n_out)
        blob = identity + ca.__version__.encode() + " ".join(CFLAGS).encode()
        self.key = hashlib.sha256(blob).hexdigest()[:24]
        self.path = cache_dir() / f"{self.name}-{self.key}.so"
        self._call = None
        self._pending = None  # (compiler process or None, waiting for the slot) until the library is there
        self._countdown = POLL_EVERY
        self.error: str | None = None
        if compile and os.environ.get("ANIMTOOL_NO_COMPILE", "") not in ("1", "true", "yes"):
            try:
                if self.key in _LOADED or self.path.exists():
                    self._bind()
                else:
                    self._start_compile()
            except Exception as e:  # noqa: BLE001 - any failure: the CasADi evaluator, same numbers
                self._give_up(e)

    @staticmethod
    def _check(fun) -> None:
        if fun.n_in() != 1 or fun.n_out() != 1:
            raise ValueError("DenseFunction takes one input and one output")
        if not (fun.sparsity_in(0).is_dense() and fun.sparsity_out(0).is_dense()):
            raise ValueError("DenseFunction needs a dense input and a dense output")

    @property
    def fun(self):
        """The CasADi function (built on first use when it was given as a builder)."""
        if self._fun is None:
            fun = self._build()
            self._check(fun)
            if (fun.name(), int(fun.nnz_in(0)), int(fun.nnz_out(0))) != (self.name, self.n_in, self.n_out):
                raise ValueError(f"the built function {fun.name()} does not match its spec")
            self._fun = fun
        return self._fun

    @property
    def compiled(self) -> bool:
        """Whether calls run the compiled library now."""
        return self._call is not None

    # ----------------------------------------------------------------- compiling
    def _give_up(self, e: Exception) -> None:
        self._pending = None
        self.error = f"{type(e).__name__}: {e}"
        _say(f"compiled QP data unavailable ({self.error}); using CasADi's evaluator")

    def _start_compile(self) -> None:
        """Write the C source and start a detached, niced compiler that puts the library
        in the cache (atomically). One compile at a time per cache (a lock file): a QP's
        compile takes a core for 5-15 s and the clip being generated needs it too; a
        function waiting for its turn keeps CasADi's evaluator and tries again later."""
        import casadi as ca

        cc = compiler()
        if cc is None:
            raise RuntimeError("no C compiler (cc, gcc or $CC)")
        d = self.path.parent
        d.mkdir(parents=True, exist_ok=True)
        slot = d / "compiling.lock"
        try:
            os.close(os.open(slot, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:  # another compile runs: wait for the slot
            try:
                if time.time() - slot.stat().st_mtime > STALE_LOCK_S:  # left by a compile that died
                    slot.unlink(missing_ok=True)
            except OSError:
                pass
            self._pending = None, True
            return
        try:
            if self.path.exists():  # compiled by another process meanwhile
                slot.unlink(missing_ok=True)
                self._pending = None, True
                return
            work = d / f"{self.name}-{self.key}.build"
            shutil.rmtree(work, ignore_errors=True)
            work.mkdir()
            cg = ca.CodeGenerator(f"{self.name}.c", {"with_header": False})
            cg.add(self.fun)
            src = Path(cg.generate(str(work) + os.sep))
        except BaseException:
            slot.unlink(missing_ok=True)
            raise
        part = work / "lib.so"
        q = shlex.quote
        nice = "nice -n 10 " if shutil.which("nice") else ""
        script = (f"{nice}{q(cc)} {' '.join(CFLAGS)} -o {q(str(part))} {q(str(src))} -lm > {q(str(work / 'log'))}"
                  f" 2>&1 && mv -f {q(str(part))} {q(str(self.path))}; rc=$?; rm -f {q(str(slot))};"
                  f" [ $rc -eq 0 ] && rm -rf {q(str(work))}; exit $rc")
        proc = subprocess.Popen(["/bin/sh", "-c", script], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, process_group=0)
        self._pending = proc, False
        COMPILES.append(self.key)
        _say(f"compiling the QP's data ({self.n_in} inputs) into {self.path} (CasADi evaluates it meanwhile)")

    def _poll(self, block: bool = False) -> None:
        """Bind the library if its compile has finished, start the compile if the slot
        is free (``block``: until the library is there or the compile failed)."""
        try:
            while True:
                proc, waiting = self._pending
                if proc is not None:
                    rc = proc.wait() if block else proc.poll()
                    if rc is not None:
                        if rc != 0 or not self.path.exists():
                            log = self.path.with_suffix(".build") / "log"
                            msg = log.read_text()[:300] if log.exists() else f"exit status {rc}"
                            raise RuntimeError(f"{Path(compiler() or 'cc').name} failed: {msg.strip()}")
                        break
                elif self.path.exists():
                    break
                elif waiting:
                    self._start_compile()
                    if self._pending[0] is not None:
                        continue
                if not block:
                    return
                time.sleep(0.05)
            self._pending = None
            self._bind()
        except Exception as e:  # noqa: BLE001
            self._give_up(e)

    def wait(self) -> bool:
        """Block until a pending compile has finished; whether calls are now compiled."""
        if self._pending is not None:
            self._poll(block=True)
        return self.compiled

    def _bind(self) -> None:
        lib = _LOADED.get(self.key)
        if lib is None:
            try:
                lib = ctypes.CDLL(str(self.path))
            except OSError:  # a damaged library (a full disk, say): removed, so a later run compiles it again
                self.path.unlink(missing_ok=True)
                raise
            _LOADED[self.key] = lib
        fn = getattr(lib, self.name)  # RTLD_LOCAL: one name in many libraries is fine
        fn.restype = ctypes.c_int
        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_int]
        # the work sizes, from the library itself (the function need not be built)
        work = getattr(lib, f"{self.name}_work")
        work.restype = ctypes.c_int
        sz = [ctypes.c_longlong(0) for _ in range(4)]
        if work(*[ctypes.byref(x) for x in sz]) != 0:
            raise RuntimeError("the compiled function reports no work sizes")
        sz_arg, sz_res, sz_iw, sz_w = (int(x.value) for x in sz)
        n_in = getattr(lib, f"{self.name}_n_in")
        n_out = getattr(lib, f"{self.name}_n_out")
        n_in.restype = n_out.restype = ctypes.c_longlong
        if (n_in(), n_out()) != (1, 1):
            raise RuntimeError("the cached library is not a one-input, one-output function")
        self._iw = np.zeros(max(sz_iw, 1), dtype=np.int64)
        self._w = np.zeros(max(sz_w, 1))
        arg = (ctypes.c_void_p * max(sz_arg, 1))()
        res = (ctypes.c_void_p * max(sz_res, 1))()
        arg[0] = self.z.ctypes.data
        res[0] = self.out.ctypes.data
        iw, w = self._iw.ctypes.data, self._w.ctypes.data
        self._keep = (arg, res)  # the pointer tables live as long as this object
        self._call = lambda: fn(arg, res, iw, w, 0)

    # ----------------------------------------------------------------- calling
    def __call__(self) -> np.ndarray:
        """Evaluate at ``self.z`` into ``self.out`` (returned)."""
        if self._call is not None:
            if self._call() != 0:
                raise RuntimeError("compiled QP data function failed")
            return self.out
        if self._pending is not None:
            self._countdown -= 1
            if self._countdown <= 0:
                self._countdown = POLL_EVERY
                self._poll()
                if self._call is not None:
                    return self()
        self.out[:] = np.asarray(self.fun(self.z)).ravel()
        return self.out

    def evaluate_uncompiled(self) -> np.ndarray:
        """CasADi's evaluator at ``self.z`` (a new array; ``out`` untouched)."""
        return np.asarray(self.fun(self.z)).ravel()
