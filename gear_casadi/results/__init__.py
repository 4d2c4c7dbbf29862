"""Result objects and their storage (CSV columns plus JSON metadata; never pickle)."""

from .branch import SPECIAL_KINDS, Branch, BranchEnd, SpecialPoint, jsonable, load_branch, save_branches, versions

__all__ = ["SPECIAL_KINDS", "Branch", "BranchEnd", "SpecialPoint", "jsonable", "load_branch", "save_branches",
           "versions"]
