"""Allen's 13 interval relations, in Python and as SPARQL FILTER expressions over start/end seconds.

    relation(Interval(0, 2), Interval(2, 5))  # Allen.MEETS
    sparql_filter(Allen.BEFORE, ("?s1", "?e1"), ("?s2", "?e2"))  # '?e1 < ?s2'

Intervals are closed, [start, end] with start <= end, in seconds on the stream's clock. A fact
seen in clips covering [s, e] *holds during* [a, b] only when [a, b] lies inside [s, e]
(`holds_during`): KnowRob's `during` answers yes for query intervals that reach outside the
fact's scope; this does not.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


@dataclass(frozen=True, order=True)
class Interval:
    start: float
    end: float

    def __post_init__(self):
        if self.end < self.start:
            raise ValueError(f"interval ends before it starts: [{self.start}, {self.end}]")


class Allen(str, Enum):
    BEFORE = "before"
    AFTER = "after"
    MEETS = "meets"
    MET_BY = "met_by"
    OVERLAPS = "overlaps"
    OVERLAPPED_BY = "overlapped_by"
    STARTS = "starts"
    STARTED_BY = "started_by"
    DURING = "during"
    CONTAINS = "contains"
    FINISHES = "finishes"
    FINISHED_BY = "finished_by"
    EQUALS = "equals"

    @property
    def inverse(self) -> "Allen":
        return _INVERSE[self]


_INVERSE = {
    Allen.BEFORE: Allen.AFTER, Allen.MEETS: Allen.MET_BY, Allen.OVERLAPS: Allen.OVERLAPPED_BY,
    Allen.STARTS: Allen.STARTED_BY, Allen.DURING: Allen.CONTAINS, Allen.FINISHES: Allen.FINISHED_BY,
    Allen.EQUALS: Allen.EQUALS,
}
_INVERSE.update({v: k for k, v in list(_INVERSE.items())})

# The defining comparisons, x = [xs, xe], y = [ys, ye]; exactly one holds for proper intervals.
_DEFINITIONS: dict[Allen, str] = {
    Allen.BEFORE: "{xe} < {ys}",
    Allen.AFTER: "{ye} < {xs}",
    Allen.MEETS: "{xs} < {xe} && {xe} = {ys} && {ys} < {ye}",
    Allen.MET_BY: "{ys} < {ye} && {ye} = {xs} && {xs} < {xe}",
    Allen.OVERLAPS: "{xs} < {ys} && {ys} < {xe} && {xe} < {ye}",
    Allen.OVERLAPPED_BY: "{ys} < {xs} && {xs} < {ye} && {ye} < {xe}",
    Allen.STARTS: "{xs} = {ys} && {xe} < {ye}",
    Allen.STARTED_BY: "{xs} = {ys} && {ye} < {xe}",
    Allen.DURING: "{ys} < {xs} && {xe} < {ye}",
    Allen.CONTAINS: "{xs} < {ys} && {ye} < {xe}",
    Allen.FINISHES: "{xe} = {ye} && {ys} < {xs}",
    Allen.FINISHED_BY: "{xe} = {ye} && {xs} < {ys}",
    Allen.EQUALS: "{xs} = {ys} && {xe} = {ye}",
}


def holds(rel: Allen, x: Interval, y: Interval) -> bool:
    """Whether `x rel y`."""
    xs, xe, ys, ye = x.start, x.end, y.start, y.end
    if rel is Allen.BEFORE:
        return xe < ys
    if rel is Allen.AFTER:
        return ye < xs
    if rel is Allen.MEETS:
        return xs < xe and xe == ys and ys < ye
    if rel is Allen.MET_BY:
        return ys < ye and ye == xs and xs < xe
    if rel is Allen.OVERLAPS:
        return xs < ys < xe < ye
    if rel is Allen.OVERLAPPED_BY:
        return ys < xs < ye < xe
    if rel is Allen.STARTS:
        return xs == ys and xe < ye
    if rel is Allen.STARTED_BY:
        return xs == ys and ye < xe
    if rel is Allen.DURING:
        return ys < xs and xe < ye
    if rel is Allen.CONTAINS:
        return xs < ys and ye < xe
    if rel is Allen.FINISHES:
        return xe == ye and ys < xs
    if rel is Allen.FINISHED_BY:
        return xe == ye and xs < ys
    return xs == ys and xe == ye


def relation(x: Interval, y: Interval) -> Allen | None:
    """The one Allen relation between two proper intervals (None only for degenerate points
    that touch, where Allen's algebra has no answer)."""
    for rel in Allen:
        if holds(rel, x, y):
            return rel
    return None


def within(x: Interval, y: Interval) -> bool:
    """x lies inside y, ends included: during, starts, finishes or equals."""
    return y.start <= x.start and x.end <= y.end


def holds_during(fact: Interval, query: Interval) -> bool:
    """A fact observed over `fact` holds throughout `query` only if `query` lies inside it."""
    return within(query, fact)


def sparql_filter(rel: Allen, x: tuple[str, str] = ("?xs", "?xe"),
                  y: tuple[str, str] = ("?ys", "?ye")) -> str:
    """The relation as a SPARQL boolean expression over start/end variables or literals."""
    return _DEFINITIONS[rel].format(xs=x[0], xe=x[1], ys=y[0], ye=y[1])
