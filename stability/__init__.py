"""tripedal's generic hybrid-systems engine.

Knows nothing of robots: a model hands it a :class:`HybridSystem` and a
:class:`Section`; the engine simulates, builds the differentiable Poincaré
map, finds fixed points, multipliers, sweeps and continuations.
"""
from .system import (EITHER, FALLING, RISING, Guard, HybridSystem, Mode, ModeSequence, Section,
                     Transition, Variable)
from .simulate import (FailureEvent, GuardNotReached, SimulationError, TooManyEvents, Trajectory,
                       simulate)
from .poincare import MapError, PoincareMap, poincare_map
from .floquet import (Multiplier, finite_difference_jacobian, floquet_multipliers,
                      liouville_multiplier, saltation_jacobian)
from .orbit import (FixedPoint, NoFixedPoint, SequenceChanged, first_return, section_points, section_returns,
                    simulated_map)
from .checks import cross_checks, decay_check, match_multipliers
from .fixed_points import fixed_point, fixed_points
from .sweep import Grid, PointResult, iter_sweep, sweep
from .robustness import Extent, Trial, basin_extent
from .optimize import Objective, Optimum, OrbitNLP, distance_objective, optimize_orbit, verify_optimum
from .reduced import ReducedOrbitNLP, StartNotEvaluable, optimize_following_sequences, optimize_reduced
from .continuation import (Branch, BranchPoint, HomotopyFailed, HomotopyStep, PiecewiseBranch, SequenceSwitch,
                           continuation, continuation_across, homotopy)

__all__ = [name for name in dir() if not name.startswith("_")]
