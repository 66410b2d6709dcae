"""What a Poincaré map returns, and how it fails: shared by its integration routes
(``stability.poincare``, CVODES; ``stability.variational``, the variational equations)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


class MapError(RuntimeError):
    """The map could not be evaluated along its mode sequence."""


#: s; the event Newton iterations stop once the step in the event time is below this.
EVENT_TIME_STEP = 1e-12


@dataclass
class MapValue:
    z_next: np.ndarray
    durations: np.ndarray            # s, one per segment
    jacobian: np.ndarray | None = None             # dz_next/dz
    parameter_jacobian: np.ndarray | None = None   # dz_next/dp
