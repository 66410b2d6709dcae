"""Built CasADi functions kept on disk, so that a later process does not build them again.

Building a robot's symbolic functions (the controller, the contact solve and the guards written
out as SX graphs by Python code) takes longer than the numerics of one fixed point: about 8 s of
a warm ``tripedal fixed-point minitaur`` before this cache (BENCHMARKS.md). A system that
carries a ``fingerprint`` (see :attr:`stability.system.HybridSystem.fingerprint`) has each
function it builds for a purpose named by a key (``("simulation", mode, "f")``, say) saved under
a hash of (fingerprint, key, CasADi version); the next process loads it instead of building it.

The fingerprint must change whenever a built function could: a model sets it from everything
it is built from (its construction values and the source of the code that writes its
expressions, :func:`source_fingerprint`). A system without one (the templates, which build in
milliseconds) is built every time. ``TRIPEDAL_FUNCTION_CACHE=0`` switches the disk cache off;
an entry that cannot be read is rebuilt (with a warning) and rewritten. The directory is
``stability.compiled.cache_dir() / "functions"``, one folder per *generation* (the fingerprint's
part before its first "-": a model puts its source fingerprint there); a generation not written
to for a day is removed when another one is written, so edits of the code do not pile up
entries (the robot's full test run writes ~1 GB). Within a process every function is built or
loaded once per system (``system.derived``).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import time
import warnings
from pathlib import Path
from typing import Callable, Iterable

import casadi as ca

from .compiled import cache_dir

FUNCTION_CACHE_ENV = "TRIPEDAL_FUNCTION_CACHE"
#: Bumped whenever what a key means changes, so that old entries are not reused.
FORMAT = "tripedal-functions-1"
_MEMO = "function-cache"


def enabled() -> bool:
    return os.environ.get(FUNCTION_CACHE_ENV, "1").strip().lower() not in ("0", "off", "false", "no", "never")


def source_fingerprint(*roots: str | Path) -> str:
    """sha256 of every file under the folders ``roots`` that can shape an expression (``.py``
    sources and ``.toml``/``.json``/``.urdf`` data, by relative path and content)."""
    digest = hashlib.sha256()
    for root in roots:
        root = Path(root)
        for path in sorted(p for p in root.rglob("*") if p.suffix in (".py", ".toml", ".json", ".urdf")
                           and "__pycache__" not in p.parts):
            digest.update(str(path.relative_to(root.parent)).encode())
            digest.update(b"\0")
            digest.update(path.read_bytes())
            digest.update(b"\0")
    return digest.hexdigest()


def fingerprint(parts: Iterable[object]) -> str:
    """A fingerprint from ``repr`` of each part (construction values, source fingerprints)."""
    digest = hashlib.sha256(FORMAT.encode())
    for part in parts:
        digest.update(repr(part).encode())
        digest.update(b"\0")
    return digest.hexdigest()


def identity(print_: str | None, key: tuple) -> str | None:
    """The name of ``key``'s function under fingerprint ``print_`` (None: no fingerprint, or the
    cache is off). It also keys the function's compiled library (``compile_functions(identity=)``)."""
    if not print_ or not enabled():
        return None
    return hashlib.sha256(f"{FORMAT}\0{print_}\0{key!r}\0{ca.__version__}".encode()).hexdigest()


def generation(print_: str) -> str:
    """The folder of a fingerprint's entries: its part before the first "-" (a model puts its
    source fingerprint there, so that one edit of the code starts one new generation), else "0"."""
    head = print_.split("-", 1)[0] if "-" in print_ else "0"
    return "".join(ch for ch in head if ch.isalnum())[:32] or "0"


#: s; a generation of entries not written to for this long is removed when another one is written
#: (each edit of the source starts a generation: the robot's full test run writes ~1 GB of them)
STALE_AFTER_S = 86400.0
_PRUNED: set[str] = set()


def prune(keep: str, older_than_s: float = STALE_AFTER_S) -> int:
    """Remove every generation but ``keep`` not written to for ``older_than_s``; returns how many."""
    removed = 0
    root = directory()
    if not root.is_dir():
        return 0
    now = time.time()
    for folder in root.iterdir():
        if folder.is_dir() and folder.name != keep and now - folder.stat().st_mtime > older_than_s:
            shutil.rmtree(folder, ignore_errors=True)
            removed += 1
    return removed


def cached_function(key: tuple, build: Callable[[], ca.Function], *, fingerprint: str | None,
                    memo: dict) -> ca.Function:
    """The function ``build()`` makes for ``key``: from ``memo`` (this process), else from disk
    (when there is a ``fingerprint``), else built (and saved)."""
    if key in memo:
        return memo[key]
    name = identity(fingerprint, key)
    path = None if name is None else directory() / generation(fingerprint) / f"{name}.casadi"
    fn = None
    if path is not None and path.exists():
        try:
            fn = ca.Function.load(str(path))
        except Exception as exc:  # noqa: BLE001 - a truncated or foreign file: rebuild it
            warnings.warn(f"function cache entry {path} for {key!r} could not be read ({exc}); rebuilding it",
                          RuntimeWarning, stacklevel=2)
    if fn is None:
        fn = build()
        if path is not None:
            _save(fn, path)
            if path.parent.name not in _PRUNED:   # once per generation and process
                _PRUNED.add(path.parent.name)
                prune(path.parent.name)
    memo[key] = fn
    return fn


def system_function(system, key: tuple, build: Callable[[], ca.Function]) -> ca.Function:
    """:func:`cached_function` for a :class:`~stability.system.HybridSystem` (its fingerprint,
    its ``derived`` memo)."""
    return cached_function(key, build, fingerprint=system.fingerprint, memo=system.derived.setdefault(_MEMO, {}))


def system_identity(system, key: tuple) -> str | None:
    return identity(system.fingerprint, key)


def directory() -> Path:
    return cache_dir() / "functions"


def info() -> dict:
    """Entries and total size [bytes] of the function cache, and whether it is on."""
    files = list(directory().rglob("*.casadi")) if directory().is_dir() else []
    return {"directory": str(directory()), "entries": len(files), "bytes": sum(f.stat().st_size for f in files),
            "enabled": enabled()}


def clear() -> int:
    """Remove every entry (and leftover temporary file); returns the entries removed."""
    removed = 0
    if directory().is_dir():
        removed = len(list(directory().rglob("*.casadi")))
        shutil.rmtree(directory(), ignore_errors=True)
    return removed


def _save(fn: ca.Function, path: Path) -> None:
    """Write atomically (a temporary file, then os.replace); a failure only costs the next build."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
        os.close(handle)
        try:
            fn.save(tmp)
            os.replace(tmp, path)
        finally:
            if os.path.exists(tmp):
                os.unlink(tmp)
    except OSError as exc:
        warnings.warn(f"function cache entry {path} not written ({exc})", RuntimeWarning, stacklevel=3)
