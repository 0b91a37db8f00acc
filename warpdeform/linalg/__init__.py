"""Prefactored sparse linear solves and fixed-value quadratic minimization, behind one interface
with several backends (scipy, cholespy, Warp CG, dense Schur complements on a Warp device)."""

from ..core.lazy import lazy_exports

__all__, __getattr__, __dir__ = lazy_exports(
    __name__,
    {
        "Factorization": "solvers",
        "SolveInfo": "solvers",
        "ConvergenceError": "solvers",
        "FactorizationError": "solvers",
        "factorize": "solvers",
        "available_backends": "solvers",
        "register_backend": "solvers",
        "SchurComplement": "schur",
        "MinQuadWithFixed": "quadratic",
        "min_quad_with_fixed": "quadratic",
    },
    submodules=("solvers", "quadratic", "checks", "schur"),
)
