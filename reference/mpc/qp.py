"""The QP solvers of the Gauss-Newton SQP (:mod:`reference.mpc.sqp`), behind one contract (Section 3, Remark 1).

Each solves  ``min 0.5 d'Bd + g'd  s.t.  A d >= lo_A,  lo <= d <= hi``  and returns the step, the multipliers
``y >= 0`` of the rows of ``A``, the working set it ended with (int8 over the variables' bounds then the rows: -1 at
the lower bound, +1 at the upper, 0 free), and its iteration count; ``None`` when it reports the QP infeasible.
``active`` (the same int8 layout, or None) is the warm start where the solver takes one (DAQP).  The dense
solvers take ndarrays; :func:`load_sparse_solver`'s takes scipy.sparse CSC matrices ``B`` and ``A``.
"""

from __future__ import annotations

import importlib

import numpy as np

from ..exceptions import ParameterError, SolverError

__all__ = ["QP_SOLVERS", "load_qp_solver", "load_sparse_solver"]

#: QP solvers :func:`minimize_sqp` can call, by ``[mpc] sqp_qp`` name, with the package that provides each
#: (DAQP, a dual active-set method for embedded MPC, and PIQP, a proximal interior-point method; ProxSuite, OSQP
#: and Clarabel were measured too, ``benchmarks/sqp_compare.py``).
QP_SOLVERS = {"daqp": "daqp", "piqp": "piqp"}

_INF = 1e30  # "no bound" for the QP solvers that take finite numbers only (DAQP's DAQP_INF)


def load_qp_solver(name):
    """The QP solver ``name`` of :data:`QP_SOLVERS` (the SQP of Eqs. (21)-(25) needs one; Section 3).

    Parameters
    ----------
    name : str
        ``"daqp"`` or ``"piqp"``.

    Returns
    -------
    callable
        ``solve(B, g, A, lo_A, lo, hi, active) -> (d, y, active, iterations)`` or ``None`` when infeasible.

    Raises
    ------
    ParameterError
        Unknown name.
    ImportError
        The package is not installed (one line naming it).
    """
    if name not in QP_SOLVERS:
        raise ParameterError(f"mpc.sqp_qp: expected one of {', '.join(map(repr, QP_SOLVERS))}, got {name!r}")
    try:
        module = importlib.import_module(QP_SOLVERS[name])
    except ImportError as exc:
        raise ImportError(f"[mpc] solver = 'sqp' with sqp_qp = {name!r} needs the {QP_SOLVERS[name]!r} package "
                          f"({exc}): pip install {QP_SOLVERS[name]}") from None
    return _ADAPTERS[name](module)


def _working_set(lower, upper, tol=0.0):
    """int8 working set from the multipliers of the lower and upper sides (``> tol`` counts as active)."""
    return (np.asarray(upper) > tol).astype(np.int8) - (np.asarray(lower) > tol).astype(np.int8)


def _daqp_adapter(daqp):
    def solve(B, g, A, lo_A, lo, hi, active):
        P, m = len(g), len(lo_A)
        sense = np.zeros(P + m, dtype=np.int32)
        if active is not None:
            sense[active > 0] = 1  # DAQP: active (1), at the lower bound (2)
            sense[active < 0] = 3
        d, _, flag, inf = daqp.solve(B, g, A, np.concatenate([hi, np.full(m, _INF)]), np.concatenate([lo, lo_A]), sense)
        if flag == -1:  # infeasible
            return None
        if flag < 0:
            raise SolverError(f"QP (DAQP): expected exit flag 1, got {flag}")
        lam = inf["lam"]
        return d, np.maximum(-lam[P:], 0.0), _working_set(-lam, lam), int(inf["iterations"])

    return solve


def _piqp_adapter(piqp, sparse=False):
    """PIQP's dense solver, or with ``sparse`` its sparse one (``B`` and ``A`` then scipy.sparse CSC matrices)."""
    def solve(B, g, A, lo_A, lo, hi, active):
        s = piqp.SparseSolver() if sparse else piqp.DenseSolver()
        s.settings.verbose = False
        if sparse:
            s.setup(B, g, None, None, -A, None, -lo_A, lo, hi)
        else:
            s.setup(np.asfortranarray(B), g, None, None, np.asfortranarray(-A), None, -lo_A, lo, hi)
        st = s.solve()
        if st == piqp.PIQP_PRIMAL_INFEASIBLE:
            return None
        if st != piqp.PIQP_SOLVED:
            raise SolverError(f"QP (PIQP): expected status solved, got {st}")
        r = s.result
        y = np.maximum(np.asarray(r.z_u), 0.0)
        act = np.concatenate([_working_set(r.z_bl, r.z_bu, 1e-9), -(y > 1e-9).astype(np.int8)])
        return np.asarray(r.x), y, act, int(r.info.iter)

    return solve


_ADAPTERS = {"daqp": _daqp_adapter, "piqp": _piqp_adapter}


def load_sparse_solver():
    """PIQP's sparse solver for the SQP's large QPs (Section 3, Remark 1; the contract above, ``B`` and ``A`` as CSC
    matrices), or None when PIQP is not installed: the SQP then keeps them on the dense solver it was given."""
    try:
        return _piqp_adapter(importlib.import_module("piqp"), sparse=True)
    except ImportError:
        return None
