"""What a Poincaré map returns, and how it fails: shared by its integration routes
(``stability.poincare``, CVODES; ``stability.variational``, the variational equations)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MapError(RuntimeError):
    """The map could not be evaluated along its mode sequence."""


#: s; the event Newton iterations stop once the step in the event time is below this.
EVENT_TIME_STEP = 1e-12


def check_sequence(sequence, section) -> None:
    """A map's mode sequence must be non-empty, start in the section's mode and end on its guard."""
    if not len(sequence):
        raise ValueError("a Poincaré map needs a non-empty mode sequence")
    last = sequence.transitions[-1]
    if (last.mode, last.guard) != (section.mode, section.guard):
        raise ValueError(f"mode sequence {sequence} does not end on the section "
                         f"{section.mode}[{section.guard}]")
    if sequence.transitions[0].mode != section.mode:
        raise ValueError(f"mode sequence {sequence} does not start in the section's mode {section.mode!r}")


@dataclass
class MapValue:
    z_next: np.ndarray
    durations: np.ndarray            # s, one per segment
    jacobian: np.ndarray | None = None             # dz_next/dz
    parameter_jacobian: np.ndarray | None = None   # dz_next/dp
