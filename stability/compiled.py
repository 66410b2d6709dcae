"""Compiled CasADi functions with an on-disk cache.

Where a C compiler is found, an SX function is turned into C by CasADi's code generator,
compiled once into a shared library and loaded back with ``casadi.external``. The library is
cached on disk under a key made of the function's serialized form, the derivatives compiled with
it, the compiler flags, the compiler and the CasADi version, so a later process (a second run, a
sweep worker) loads it and compiles nothing.

Nothing here is needed for correctness. Without a compiler, with ``TRIPEDAL_COMPILE=0``, or when
a compile or a load fails (a warning says which and why), the function is handed back unchanged
and runs in CasADi's virtual machine, only slower.

Policy (the ``policy`` argument, else ``$TRIPEDAL_COMPILE``): ``"never"`` (``0``), ``"always"``
(``1``), or ``"auto"`` (the default): compile a function (or a group of functions) of at least
:data:`AUTO_MIN_INSTRUCTIONS` CasADi instructions. Below that the virtual machine costs about as
much as the call itself, so compiling pays nothing (BENCHMARKS.md has the numbers).

Cache directory: ``$TRIPEDAL_CACHE_DIR``, else ``$XDG_CACHE_HOME/tripedal``, else
``~/.cache/tripedal``. Entries are written atomically (compiled in a private temporary folder,
linked to a temporary file, then ``os.replace``), and a per-entry lock file makes a second process
that wants the same library wait for the first instead of compiling it again.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import casadi as ca

try:
    import fcntl
except ImportError:   # not POSIX: concurrent processes may compile the same entry twice (still atomic)
    fcntl = None

COMPILE_ENV = "TRIPEDAL_COMPILE"
CACHE_ENV = "TRIPEDAL_CACHE_DIR"
QUIET_ENV = "TRIPEDAL_COMPILE_QUIET"
POLICIES = ("never", "auto", "always")
_POLICY_WORDS = {"0": "never", "off": "never", "false": "never", "no": "never", "never": "never",
                 "1": "always", "on": "always", "true": "always", "yes": "always", "always": "always",
                 "auto": "auto", "": "auto"}

#: "auto" compiles a function (or a group) of at least this many CasADi instructions.
AUTO_MIN_INSTRUCTIONS = 1000
#: Flags of the functions evaluated in the hot loops: the function and its first forward derivative.
HOT_FLAGS = ("-O1",)
#: Flags of the derivatives CasADi needs to *build* its sensitivity integrators but rarely calls:
#: the second forward derivative and the Jacobian (on the robot's triple-stance vector field gcc
#: took 111 s for the former at -O1 and 3 s at -O0, with no measurable change in the map's speed).
COLD_FLAGS = ("-O0",)
#: s; a compiler process taking longer than this is stopped and the function stays in the VM.
COMPILE_TIMEOUT = 1800.0
#: Bumped whenever what goes into a library changes, so that old entries are not reused.
FORMAT = "tripedal-compiled-1"
SUFFIX = ".so"


@dataclass
class CompileStats:
    """What this process did: libraries compiled (and their wall time), cache hits, fallbacks."""

    compiled: int = 0
    compile_seconds: float = 0.0
    disk_hits: int = 0
    memory_hits: int = 0
    fallbacks: int = 0


STATS = CompileStats()
_OVERRIDE: list[str] = []   # innermost policy of the active `policy_override` blocks
_LOADED: dict[str, list[ca.Function]] = {}   # library path -> its functions, loaded in this process


# -- configuration ------------------------------------------------------------------------------
def resolve_policy(policy: str | None = None) -> str:
    """"never", "auto" or "always": ``policy`` if given, else that of the innermost
    :func:`policy_override` block, else ``$TRIPEDAL_COMPILE`` (default auto)."""
    if policy is None and _OVERRIDE:
        return _OVERRIDE[-1]
    if policy is None:
        raw = os.environ.get(COMPILE_ENV, "auto")
        word = _POLICY_WORDS.get(raw.strip().lower())
        if word is None:
            raise ValueError(f"{COMPILE_ENV}={raw!r}: expected 0 (never), 1 (always) or auto")
        return word
    if policy not in POLICIES:
        raise ValueError(f"compile policy = {policy!r}: expected one of {POLICIES}")
    return policy


@contextmanager
def policy_override(policy: str):
    """Within the block, functions built without an explicit policy use ``policy``
    (e.g. to time the same job compiled and in the VM in one process)."""
    _OVERRIDE.append(resolve_policy(policy))
    try:
        yield
    finally:
        _OVERRIDE.pop()


def cache_dir() -> Path:
    """Where compiled libraries are kept (not created here)."""
    explicit = os.environ.get(CACHE_ENV)
    if explicit:
        return Path(explicit).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "tripedal"


def _progress(message: str) -> None:
    """A line on stderr while a library compiles (seconds to minutes on a cold cache);
    ``$TRIPEDAL_COMPILE_QUIET=1`` silences it."""
    if os.environ.get(QUIET_ENV, "").strip() not in ("1", "true", "yes"):
        print(f"tripedal: {message}", file=sys.stderr, flush=True)


def find_compiler() -> str | None:
    """Path of the C compiler: ``$CC`` if set, else gcc, else cc; None if there is none."""
    names = [os.environ["CC"]] if os.environ.get("CC") else ["gcc", "cc"]
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    return None


_COMPILER_IDS: dict[str, str] = {}


def _compiler_id(compiler: str) -> str:
    """The compiler's path and version line (part of the cache key)."""
    if compiler not in _COMPILER_IDS:
        try:
            out = subprocess.run([compiler, "--version"], capture_output=True, text=True, timeout=60)
            version = (out.stdout or out.stderr).splitlines()[0] if (out.stdout or out.stderr) else "?"
        except (OSError, subprocess.SubprocessError):
            version = "?"
        _COMPILER_IDS[compiler] = f"{compiler} {version}"
    return _COMPILER_IDS[compiler]


# -- the cache ----------------------------------------------------------------------------------
def cache_info() -> dict:
    """Directory, number of entries, total size [bytes], the compiler found and the policy."""
    root = cache_dir()
    entries = sorted(root.glob(f"*{SUFFIX}")) if root.is_dir() else []
    compiler = find_compiler()
    return {"directory": str(root), "entries": len(entries), "bytes": sum(p.stat().st_size for p in entries),
            "compiler": compiler, "compiler_version": _compiler_id(compiler).split(" ", 1)[1] if compiler else None,
            "policy": resolve_policy(), "casadi": ca.__version__}


def clear_cache() -> int:
    """Remove every library, lock file and leftover temporary folder; returns the entries removed."""
    root = cache_dir()
    for loaded in [k for k in _LOADED if Path(k).parent == root]:
        del _LOADED[loaded]
    if not root.is_dir():
        return 0
    shutil.rmtree(root / "index", ignore_errors=True)
    removed = 0
    for path in root.iterdir():
        if path.suffix == SUFFIX:
            path.unlink(missing_ok=True)
            removed += 1
        elif path.suffix == ".lock" or path.name.endswith(".tmp"):
            path.unlink(missing_ok=True)
        elif path.is_dir() and path.name.startswith("."):
            shutil.rmtree(path, ignore_errors=True)
    return removed


@contextmanager
def _exclusive(lock_path: Path):
    """An exclusive lock across processes (held while one of them compiles an entry)."""
    if fcntl is None:
        yield
        return
    with open(lock_path, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


# -- building a library -------------------------------------------------------------------------
@dataclass(frozen=True)
class _Unit:
    """One object file of a library: a function and the flags it is compiled with."""

    function: ca.Function
    flags: tuple[str, ...]


def _units(fn: ca.Function, derivatives: bool) -> list[_Unit]:
    """``fn`` and, with ``derivatives``, the functions ``casadi.external`` looks for by name:
    ``fwd1_<name>`` (first forward derivative), ``fwd1_fwd1_<name>`` (CasADi's forward-sensitivity
    integrators differentiate the first once more when they are built) and ``jac_<name>``."""
    units = [_Unit(fn, HOT_FLAGS)]
    if derivatives:
        fwd = fn.forward(1)
        units += [_Unit(fwd, HOT_FLAGS), _Unit(fwd.forward(1), COLD_FLAGS), _Unit(fn.jacobian(), COLD_FLAGS)]
    return units


def _source(fn: ca.Function) -> str:
    gen = ca.CodeGenerator(f"{fn.name()}.c")
    gen.add(fn)
    return gen.dump()


def _run(cmd: list[str]) -> None:
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=COMPILE_TIMEOUT)
    if out.returncode != 0:
        tail = (out.stderr or out.stdout).strip().splitlines()[-3:]
        raise RuntimeError(f"{Path(cmd[0]).name} exited with {out.returncode}: {' | '.join(tail)}")


def _build_library(compiler: str, units: list[_Unit], target: Path) -> None:
    """Compile ``units`` (one object file each, in parallel) and link them into ``target`` atomically."""
    work = Path(tempfile.mkdtemp(prefix=f".{target.stem}-", dir=target.parent))
    try:
        jobs = []
        for i, unit in enumerate(units):
            src = work / f"u{i}.c"
            src.write_text(_source(unit.function))
            jobs.append((unit, src, work / f"u{i}.o"))
        jobs.sort(key=lambda job: -job[0].function.n_instructions())   # longest first
        with ThreadPoolExecutor(max(1, min(len(jobs), os.cpu_count() or 1))) as pool:
            list(pool.map(lambda job: _run([compiler, *job[0].flags, "-fPIC", "-c", str(job[1]), "-o", str(job[2])]),
                          jobs))
        linked = work / "lib.so.tmp"
        _run([compiler, "-shared", *[str(obj) for _, _, obj in jobs], "-o", str(linked)])
        os.replace(linked, target)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _key(compiler: str, functions: Sequence[ca.Function], derivatives: bool) -> str:
    """The cache key: serialized functions, derivative set, flags, compiler and CasADi version."""
    h = hashlib.sha256()
    for part in (FORMAT, ca.__version__, _compiler_id(compiler), repr(HOT_FLAGS),
                 repr(COLD_FLAGS if derivatives else ()), f"derivatives={derivatives}"):
        h.update(part.encode())
        h.update(b"\0")
    for fn in functions:
        h.update(fn.serialize().encode())
        h.update(b"\0")
    return h.hexdigest()


def _index_path(compiler: str, label: str, identity: str, names: Sequence[str], derivatives: bool) -> Path:
    """Where the name of ``identity``'s library is noted (``index/``): a library is keyed by its
    functions' serialized form, so an identity that changes while its functions do not (a model's
    source fingerprint after an unrelated edit) finds the library it had and compiles nothing."""
    h = hashlib.sha256(f"{FORMAT}\0{ca.__version__}\0{_compiler_id(compiler)}\0{identity}\0{list(names)}\0"
                       f"{derivatives}".encode()).hexdigest()
    return cache_dir() / "index" / f"{_label(label)}-{h[:32]}.txt"


def _loaded_by_identity(label: str, identity: str, names: Sequence[str], derivatives: bool) -> list[ca.Function] | None:
    """The library noted for ``identity`` if this process loaded it or it is on disk, else None."""
    compiler = find_compiler()
    if compiler is None:
        return None
    index = _index_path(compiler, label, identity, names, derivatives)
    try:
        target = cache_dir() / index.read_text().strip()
    except OSError:
        return None
    if target.parent != cache_dir() or target.suffix != SUFFIX:
        return None
    if str(target) in _LOADED:
        STATS.memory_hits += 1
        return list(_LOADED[str(target)])
    if not target.exists():
        return None
    try:
        loaded = [ca.external(name, str(target)) for name in names]
    except RuntimeError:   # a foreign or damaged file: build the functions and go the long way
        return None
    STATS.disk_hits += 1
    _LOADED[str(target)] = loaded
    return list(loaded)


def _note_identity(compiler: str, label: str, identity: str, names: Sequence[str], derivatives: bool,
                   target: Path) -> None:
    index = _index_path(compiler, label, identity, names, derivatives)
    try:
        index.parent.mkdir(parents=True, exist_ok=True)
        tmp = index.with_name(f"{index.name}.{os.getpid()}.tmp")
        tmp.write_text(target.name)
        os.replace(tmp, index)
    except OSError:
        pass   # only the next run's shortcut is lost


def _label(text: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in text)[:60] or "fn"


def _instructions(fn: ca.Function) -> int:
    try:
        return int(fn.n_instructions())
    except RuntimeError:   # not an SX/MX function: nothing to generate
        return -1


def compile_functions(functions: Sequence[ca.Function] | Callable[[], Sequence[ca.Function]], *, label: str,
                      derivatives: bool = False, policy: str | None = None, identity: str | None = None,
                      names: Sequence[str] | None = None) -> list[ca.Function]:
    """``functions`` compiled into one shared library (cached), or unchanged.

    With ``derivatives`` each function's library also holds the derivatives CasADi needs to put
    it in a sensitivity integrator (see :func:`_units`), so that ``casadi.external`` loads them.
    Returns the functions unchanged under policy "never", under "auto" when they are small, when
    no compiler is found, or (with a warning) when compiling or loading fails.

    ``identity`` (a string that determines the functions, e.g. a function-cache key, see
    :func:`stability.function_cache.identity`) is noted beside the library (which stays keyed by
    the functions' serialized form); with it ``functions`` may be a callable that builds them and
    ``names`` their names: the library noted for the identity is then loaded without building (or
    loading) the functions at all.
    """
    mode = resolve_policy(policy)
    if callable(functions):
        if identity is None or names is None:
            raise ValueError(f"compile_functions({label!r}): a callable needs identity and names")
        hit = None if mode == "never" else _loaded_by_identity(label, identity, names, derivatives)
        if hit is not None:
            return hit
        functions = functions()
    functions = list(functions)
    if mode == "never" or not functions:
        return functions
    sizes = [_instructions(fn) for fn in functions]
    if min(sizes) < 0 or (mode == "auto" and sum(sizes) < AUTO_MIN_INSTRUCTIONS):
        return functions
    names = [fn.name() for fn in functions]
    if len(set(names)) != len(names):   # casadi.external finds functions by name
        warnings.warn(f"tripedal: not compiling {label!r}: function names {names} are not unique",
                      RuntimeWarning, stacklevel=2)
        return functions
    compiler = find_compiler()
    if compiler is None:
        return functions
    try:
        root = cache_dir()
        target = root / f"{_label(label)}-{_key(compiler, functions, derivatives)[:32]}{SUFFIX}"
        if str(target) in _LOADED:
            STATS.memory_hits += 1
            if identity is not None:
                _note_identity(compiler, label, identity, names, derivatives, target)
            return list(_LOADED[str(target)])
        root.mkdir(parents=True, exist_ok=True)
        with _exclusive(target.with_suffix(".lock")):
            if target.exists():
                STATS.disk_hits += 1
            else:
                t0 = time.perf_counter()
                units = [u for fn in functions for u in _units(fn, derivatives)]
                _progress(f"compiling {label} ({len(units)} C functions, {sum(sizes)} CasADi instructions; "
                          f"once per machine, kept in {root})")
                _build_library(compiler, units, target)
                STATS.compiled += 1
                STATS.compile_seconds += time.perf_counter() - t0
                _progress(f"compiled {label} in {time.perf_counter() - t0:.1f} s")
        loaded = [ca.external(name, str(target)) for name in names]
    except (OSError, RuntimeError, subprocess.SubprocessError) as exc:
        STATS.fallbacks += 1
        warnings.warn(f"tripedal: compiling {label!r} failed, using CasADi's virtual machine instead "
                      f"(slower, same results): {exc}", RuntimeWarning, stacklevel=2)
        return functions
    _LOADED[str(target)] = loaded
    if identity is not None:
        _note_identity(compiler, label, identity, names, derivatives, target)
    return list(loaded)


def compile_function(fn: ca.Function, *, derivatives: bool = False, policy: str | None = None) -> ca.Function:
    """One function compiled into its own library (see :func:`compile_functions`), or unchanged."""
    return compile_functions([fn], label=fn.name(), derivatives=derivatives, policy=policy)[0]


def is_compiled(fn: ca.Function) -> bool:
    """Whether ``fn`` was loaded from a compiled library (a CasADi External)."""
    return fn.class_name() == "External"
