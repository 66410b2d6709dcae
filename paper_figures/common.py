"""Shared plumbing of the figure scripts: stored data, plot style, saving.

Every figure is drawn from a data file ``out_dir/data/<name>.json`` that
holds the inputs the data were computed with (``"inputs"``), the computed
numbers and a small metadata block (model, versions).  A figure is
recomputed only when that file is missing, was made with other inputs, or
``recompute`` is asked for; otherwise it is redrawn from the file.
"""
from __future__ import annotations

import json

import os
import sys
from pathlib import Path
from typing import Callable


from studies.jsonio import json_safe

#: Bumped whenever the content of a data file changes meaning; a file with
#: another version is recomputed.
DATA_VERSION = 1

#: Font sizes etc. for figures that go into a two-column paper at full width.
STYLE = {
    "font.size": 11,
    "axes.titlesize": 12,
    "axes.labelsize": 11,
    "legend.fontsize": 9,
    "xtick.labelsize": 10,
    "ytick.labelsize": 10,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "savefig.bbox": "tight",
    "pdf.fonttype": 42,      # TrueType in the PDF (editable text)
}


def pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (no display needed)."""
    import matplotlib

    if matplotlib.get_backend().lower() != "agg":
        try:
            matplotlib.use("Agg", force=True)
        except Exception:  # pragma: no cover - a backend already in use elsewhere
            pass
    import matplotlib.pyplot as plt

    return plt


def data_path(out_dir: Path, name: str) -> Path:
    return Path(out_dir) / "data" / f"{name}.json"


def metadata(model_name: str) -> dict:
    from studies.orbits import versions

    return {"model": model_name, "data_version": DATA_VERSION, "versions": versions(),
            "generator": "paper_figures"}


def load_or_compute(out_dir: Path, name: str, inputs: dict, compute: Callable[[dict], dict], *,
                    recompute: bool = False) -> tuple[dict, bool]:
    """The stored data of figure ``name`` if made with ``inputs``, else ``compute(inputs)``.

    Returns ``(data, computed)``.  ``inputs`` is compared as JSON, so only
    plain values belong in it.
    """
    path = data_path(out_dir, name)
    wanted = json_safe(inputs)
    if path.exists() and not recompute:
        try:
            stored = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError):
            stored = None
        if (stored and stored.get("inputs") == wanted
                and stored.get("meta", {}).get("data_version") == DATA_VERSION):
            return stored, False
    data = compute(dict(inputs))
    data = json_safe({"figure": name, "inputs": wanted, **data})
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)
    return data, True


def save(fig, out_dir: Path, name: str) -> list[Path]:
    """Save ``fig`` as ``out_dir/<name>.png`` and ``.pdf``; close it; return both paths."""
    plt = pyplot()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / f"{name}.png", out_dir / f"{name}.pdf"]
    fig.savefig(paths[0], dpi=150)
    fig.savefig(paths[1])
    plt.close(fig)
    return paths


def progress_bar(iterable=None, *, total=None, desc="", enabled=True, leave=True):
    """A tqdm bar on stderr (a plain iterable when disabled or tqdm is missing)."""
    try:
        from tqdm.auto import tqdm
    except ImportError:  # pragma: no cover
        enabled = False
    if not enabled:
        return _Quiet(iterable)
    return tqdm(iterable, total=total, desc=desc, file=sys.stderr, leave=leave, dynamic_ncols=True)


class _Quiet:
    def __init__(self, iterable):
        self.iterable = iterable

    def __iter__(self):
        return iter(self.iterable)

    def update(self, n=1):
        pass

    def set_postfix_str(self, s):
        pass

    def close(self):
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False
