"""Benchmark measurements (see BENCHMARKS.md); each module runs as ``python -m studies.benchmarks.NAME``."""
from __future__ import annotations

import json
import sys
from collections.abc import Callable


def emit(result: dict, as_json: bool, table: Callable[[dict], str]) -> int:
    """Print a benchmark's result on stdout, as JSON (every number) or as its table; returns 0."""
    if as_json:
        json.dump(result, sys.stdout, indent=2, default=str)
        print()
    else:
        print(table(result))
    return 0
