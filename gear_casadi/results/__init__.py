"""Results on disk: branches as CSV columns plus a JSON manifest (never pickle).

The result types themselves live with the layer that computes them
(:class:`~gear_casadi.periodic.branch.Branch` in :mod:`gear_casadi.periodic`, the quasi-periodic
:class:`~gear_casadi.periodic.quasi.branch.TorusBranch`) and are
re-exported here for readers of stored results.
"""

from ..periodic.branch import SPECIAL_KINDS, Branch, BranchEnd, SpecialPoint
from ..periodic.quasi.branch import TorusBranch
from ..storage import jsonable, versions
from .store import BRANCHES_FORMAT, BranchWriter, load_branch, load_branches, save_branches
from .torus_store import QUASI_PERIODIC, load_torus_branch

__all__ = ["BRANCHES_FORMAT", "QUASI_PERIODIC", "SPECIAL_KINDS", "Branch", "BranchEnd", "BranchWriter", "SpecialPoint",
           "TorusBranch", "jsonable", "load_branch", "load_branches", "load_torus_branch", "save_branches", "versions"]
