"""The base frequencies of a train's excitation: which meshes share a period, and which do not.

Every mesh frequency of a train is an exact fraction of the reference mesh frequency Lambda
(the kinematics, :mod:`gear_casadi.model.kinematics`).  When their common period is short
(at most MAX_RATIO_TERM reference mesh periods) the excitation is periodic and one base
frequency, Lambda / period, carries every element at an integer multiple.  Hunting-tooth
counts (stage 1 23/67, stage 2 19/71) make that period 67 or more mesh periods: such a
train's meshes are grouped onto several base frequencies instead, each element an integer
multiple of exactly one base, and its steady motions are quasi-periodic (tori).

Grouping rule (:func:`excitation_bases`): the reference group, led by Lambda itself (ratio 1),
comes first; each element with a frequency, in file order, joins the first group whose common
period stays at most MAX_RATIO_TERM when the element's ratio to that group's leading ratio is
added (the period is the least common multiple of those ratios' denominators); otherwise it
leads a new group.  A group's base frequency is its leading ratio over its common period.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Sequence

from ..errors import ParameterError
from .validation import MAX_RATIO_TERM

__all__ = ["ExcitationBases", "excitation_bases", "fraction_label"]


@dataclass(frozen=True)
class ExcitationBases:
    """The base frequencies of a train's excitation and where each element sits on them.

    Attributes
    ----------
    frequencies : the base frequencies, multiples of the reference mesh frequency Lambda, as
        exact Fractions; the reference group's first (one base: the excitation is periodic).
    element_bases : per element, ``(base index, integer multiple)``: the element's frequency is
        that multiple of that base.  An element without a frequency (ratio 0, a coupling) is
        ``(0, 0)``.
    reference_multiple : Lambda itself is this multiple of ``frequencies[0]`` (the shaft torque
        harmonics at l Lambda belong to the reference group): the reference group's period, in
        reference mesh periods.
    """

    frequencies: tuple[Fraction, ...]
    element_bases: tuple[tuple[int, int], ...]
    reference_multiple: int

    @property
    def count(self) -> int:
        """The number of base frequencies B."""
        return len(self.frequencies)

    @property
    def is_quasi_periodic(self) -> bool:
        """More than one base: the excitation never repeats exactly, steady motions live on tori."""
        return len(self.frequencies) > 1

    @property
    def labels(self) -> tuple[str, ...]:
        """The base frequencies as strings, multiples of Lambda ("1", "19/67", "1/2")."""
        return tuple(fraction_label(f) for f in self.frequencies)

    def element_frequency(self, index: int) -> Fraction:
        """The frequency of element ``index``, a multiple of Lambda (its multiple times its base)."""
        b, m = self.element_bases[index]
        return m * self.frequencies[b]


def fraction_label(x: Fraction) -> str:
    """A Fraction as "p/q", or "p" when whole."""
    x = Fraction(x)
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


def excitation_bases(ratios: Sequence[Fraction], *, max_period: int = MAX_RATIO_TERM) -> ExcitationBases:
    """The base frequencies of the element frequency ratios ``ratios`` (multiples of Lambda; 0 = none).

    Groups the ratios by the rule of the module docstring, with common periods up to
    ``max_period``.  Takes exact Fractions (or ints); returns an :class:`ExcitationBases`.
    Raises ParameterError for a negative or non-rational ratio.
    """
    rs = []
    for i, r in enumerate(ratios):
        if isinstance(r, float) or not isinstance(r, (int, Fraction)) or isinstance(r, bool):
            raise ParameterError(f"frequency ratio {i} must be an exact Fraction, got {r!r}")
        r = Fraction(r)
        if r < 0:
            raise ParameterError(f"frequency ratio {i} must be >= 0, got {r}")
        rs.append(r)
    # Each group: [leading ratio, common period, member indices]; the reference group led by 1.
    groups: list[list] = [[Fraction(1), 1, []]]
    for i, r in enumerate(rs):
        if r == 0:
            continue
        for g in groups:
            period = math.lcm(g[1], (r / g[0]).denominator)
            if period <= max_period:
                g[1] = period
                g[2].append(i)
                break
        else:
            groups.append([r, 1, [i]])
    where: list[tuple[int, int]] = [(0, 0)] * len(rs)
    for b, (lead, period, members) in enumerate(groups):
        for i in members:
            m = rs[i] / lead * period
            assert m.denominator == 1
            where[i] = (b, int(m))
    return ExcitationBases(
        frequencies=tuple(lead / period for lead, period, _ in groups),
        element_bases=tuple(where), reference_multiple=int(groups[0][1]),
    )
