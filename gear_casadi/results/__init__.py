"""Results on disk: branches as CSV columns plus a JSON manifest (never pickle).

The result types themselves live with the layer that computes them
(:class:`~gear_casadi.periodic.branch.Branch` in :mod:`gear_casadi.periodic`) and are
re-exported here for readers of stored results.
"""

from ..periodic.branch import SPECIAL_KINDS, Branch, BranchEnd, SpecialPoint
from ..storage import jsonable, versions
from .store import BRANCHES_FORMAT, BranchWriter, load_branch, load_branches, save_branches

__all__ = ["BRANCHES_FORMAT", "SPECIAL_KINDS", "Branch", "BranchEnd", "BranchWriter", "SpecialPoint", "jsonable",
           "load_branch", "load_branches", "save_branches", "versions"]
