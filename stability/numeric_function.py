"""A CasADi function computed in Python, with a Jacobian computed in Python.

IPOPT (through ``ca.nlpsol``) sees a symbolic graph; where a value comes from a numeric route
(the variational equations, Newton's orbit at a trial point), the graph holds a
:class:`NumericFunction`: one dense vector in, one dense vector out, its value and its Jacobian
given as Python callables. CasADi's own finite differences are switched off, so the Jacobian
used is always the one given.
"""
from __future__ import annotations

from typing import Callable

import casadi as ca
import numpy as np


class NumericFunction(ca.Callback):
    """x (n_in) -> value(x) (n_out), d value / dx = jacobian(x) (n_out x n_in).

    ``value`` and ``jacobian`` take a 1-D float array; ``name`` is CasADi's name of the function.
    Subclasses may pass bound methods of their own (set their attributes before calling this
    constructor: CasADi queries the sizes while constructing)."""

    def __init__(self, name: str, n_in: int, n_out: int, value: Callable[[np.ndarray], np.ndarray],
                 jacobian: Callable[[np.ndarray], np.ndarray]):
        ca.Callback.__init__(self)
        self._size_in, self._size_out = int(n_in), int(n_out)
        self._value, self._jacobian_of = value, jacobian
        self._jacobian = None
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 1

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self._size_in)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self._size_out)

    def eval(self, arg):
        return [self._value(np.array(arg[0], float).reshape(-1))]

    def has_jacobian(self):
        return True

    def get_jacobian(self, name, inames, onames, opts):
        self._jacobian = _Jacobian(self, name, opts)   # kept: CasADi holds a weak reference
        return self._jacobian


class _Jacobian(ca.Callback):
    """d value / d x of a :class:`NumericFunction` (inputs x and the nominal value, unused)."""

    def __init__(self, parent: NumericFunction, name: str, opts: dict):
        ca.Callback.__init__(self)
        self.parent = parent
        self.construct(name, {**opts, "enable_fd": False})

    def get_n_in(self):
        return 2

    def get_n_out(self):
        return 1

    def get_sparsity_in(self, i):
        return ca.Sparsity.dense(self.parent._size_in if i == 0 else self.parent._size_out)

    def get_sparsity_out(self, i):
        return ca.Sparsity.dense(self.parent._size_out, self.parent._size_in)

    def eval(self, arg):
        return [self.parent._jacobian_of(np.array(arg[0], float).reshape(-1))]
