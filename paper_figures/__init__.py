"""Regenerate the paper's model figures (PNG and PDF) from stored results.

``generate(out_dir)`` computes each figure's data into
``out_dir/data/<name>.json`` (inputs, numbers, metadata), then draws the
figure from that file into ``out_dir/<name>.png`` and ``.pdf``.  A data
file made with the same inputs is reused - the figure is only redrawn -
unless ``recompute=True``.  ``out_dir/report.md`` summarises the numbers
against the paper's claims.

Figures (``FIGURES`` maps name -> description):

* ``kt1``: fixed point of the AD hopper vs k_t (paper fig:kt1), affine fits;
* ``subim1``, ``subim3``: limit cycles of the AD hopper at k_t = 5.5 and 7.5
  (paper fig:subim1 and fig:subim3), with the transient from chi0 = 0.28 m;
* the robot's figures (:mod:`paper_figures.robot_figures`): ``kt2``, ``subim2``, ``subim4``,
  ``sig1``, ``sig2``, ``sigm1``, ``sigm2``, ``spectra``, ``map``, ``anchor``, ``animation``.
  Their data are robot studies of tens of minutes to hours, computed by
  ``python -m paper_figures.robot_data`` and stored; by default they are drawn from the copy
  shipped in ``paper_figures/stored`` (``robot_data=DIR`` for another).

The command line: ``tripedal figures [--out DIR] [--only NAME ...] [--robot-data DIR]``.
"""
from __future__ import annotations

from pathlib import Path
from typing import Iterable

from . import kt1, limit_cycles, robot_figures
from .common import progress_bar

#: name -> one-line description of every figure ``generate`` can make.
FIGURES: dict[str, str] = {
    kt1.NAME: kt1.DESCRIPTION,
    **{name: spec["description"] for name, spec in limit_cycles.FIGURES.items()},
    **{name: spec[1] for name, spec in robot_figures.FIGURES.items()},
}


def _check_names(only: Iterable[str] | None) -> list[str]:
    if only is None:
        return list(FIGURES)
    if isinstance(only, str):
        only = [only]
    names = list(dict.fromkeys(only))
    unknown = [n for n in names if n not in FIGURES]
    if unknown:
        raise ValueError(f"unknown figure name(s): {', '.join(map(repr, unknown))}; "
                         f"known figures: {', '.join(FIGURES)}")
    if not names:
        raise ValueError(f"no figure named; known figures: {', '.join(FIGURES)}")
    return names


def generate(out_dir, only=None, progress: bool = True, *, recompute: bool = False,
             kt_points: int = 25, kt_range=(1.0, 8.0), hops: int = 150, robot_data=None) -> list[Path]:
    """Make the figures ``only`` (default: all) in ``out_dir``; return the files written.

    Returns, per figure, the PNG, the PDF and the data file it was drawn
    from, then ``report.md``.  ``recompute`` ignores stored data.
    ``kt_points``/``kt_range`` set the k_t grid of ``kt1``; ``hops`` the
    length of the transient simulated for ``subim1``/``subim3`` (reduce both
    for a quick run).  Unknown names raise ValueError listing the known ones.  A robot figure
    whose stored study is missing is skipped with a warning on stderr and listed in the report.
    """
    import sys

    from .robot_data import STORED

    robot_data = Path(robot_data) if robot_data is not None else STORED
    names = _check_names(only)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    bar = progress_bar(names, desc="figures", enabled=progress)
    for name in bar:
        if hasattr(bar, "set_postfix_str"):
            bar.set_postfix_str(name)
        if name == kt1.NAME:
            paths += kt1.generate(out_dir, recompute=recompute, progress=progress, points=kt_points,
                                  kt_range=kt_range)
        elif name in limit_cycles.FIGURES:
            paths += limit_cycles.generate(name, out_dir, recompute=recompute, progress=progress, hops=hops)
        else:
            try:
                paths += robot_figures.generate(name, out_dir, robot_data)
            except robot_figures.MissingStudy as exc:
                print(f"tripedal figures: {name} skipped: {exc}", file=sys.stderr)
    from .report import write_report

    paths.append(write_report(out_dir, robot_data))
    return paths


__all__ = ["FIGURES", "generate"]
