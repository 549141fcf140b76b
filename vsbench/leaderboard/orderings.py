"""Which of the paper's orderings a board reproduces.

For every metric with paper figures, every pair of rows the paper puts in an order is checked
against the board: the board reproduces it where it puts the pair in the same order and the
difference is significant, reverses it where the order is the opposite and significant, and
cannot resolve it otherwise. Significance is the board's own test (``stats.rank_groups``: a
two-level bootstrap over seeds and episodes or test pairs), Holm-corrected over the pairs of
the rows with paper figures, one family per metric. A metric without per-unit values (a
model's size, which does not vary) is compared by value.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from vsbench.leaderboard.table import Row
    from vsbench.suites.results import CellResult
    from vsbench.suites.spec import SuiteSpec

REPRODUCED, REVERSED, UNRESOLVED = "reproduced", "reversed", "not resolved"
VERDICTS = (REPRODUCED, REVERSED, UNRESOLVED)
ALPHA = 0.05


@dataclass(frozen=True)
class Ordering:
    """One pair the paper orders, on one metric: ``better`` is the row the paper puts ahead."""

    metric: str
    better: str
    worse: str
    paper: tuple[float, float]  # the paper's figures, better's first
    board: tuple[float, float]  # the board's values of the same rows, in the same order
    adjusted_p: float | None  # None: not tested (see ``by_value``)
    verdict: str
    # Compared by value: no row of the metric has per-unit values (a size does not vary).
    by_value: bool = False

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Ordering:
        return cls(
            metric=str(data["metric"]),
            better=str(data["better"]),
            worse=str(data["worse"]),
            paper=(float(data["paper"][0]), float(data["paper"][1])),
            board=(float(data["board"][0]), float(data["board"][1])),
            adjusted_p=None if data.get("adjusted_p") is None else float(data["adjusted_p"]),
            verdict=str(data["verdict"]),
            by_value=bool(data.get("by_value", False)),
        )


def paper_orderings(
    spec: SuiteSpec, rows: Sequence[Row], finished: Mapping[str, Sequence[CellResult]]
) -> list[Ordering]:
    """Every pair of rows the paper orders on a board column, with the board's verdict
    (columns in board order, pairs in row order). Rows the paper ties are left out."""
    from vsbench.leaderboard import seeds

    found: list[Ordering] = []
    for key in spec.columns:
        up = spec.metrics[key].direction == "up"
        shown = {
            row.cell: (float(row.paper[key]), row.values[key].value)  # type: ignore[union-attr,arg-type]
            for row in rows
            if row.cell in finished
            and row.paper.get(key) is not None
            and row.values.get(key) is not None
        }
        if len(shown) < 2:
            continue
        ranking = seeds.ranking(
            {cell: finished[cell] for cell in shown}, key, up, f"{spec.name}/paper"
        )
        # Rows of a metric without per-unit values go by value; a pair with one row whose
        # results predate per-unit values cannot be tested, so it is not resolved.
        tested = set(ranking.letters) if ranking is not None else set()
        by_value = ranking is None
        names = list(shown)
        for place, first in enumerate(names):
            for second in names[place + 1 :]:
                paper_a, paper_b = shown[first][0], shown[second][0]
                if paper_a == paper_b:
                    continue
                a_ahead = paper_a > paper_b if up else paper_a < paper_b
                better, worse = (first, second) if a_ahead else (second, first)
                paper = (shown[better][0], shown[worse][0])
                board = (shown[better][1], shown[worse][1])
                p = None
                if ranking is not None and {first, second} <= tested:
                    p = ranking.adjusted[(first, second)]
                verdict = _verdict(board, p, up) if by_value or p is not None else UNRESOLVED
                found.append(Ordering(key, better, worse, paper, board, p, verdict, by_value))
    return found


def _verdict(board: tuple[float, float], p: float | None, up: bool) -> str:
    if board[0] == board[1] or (p is not None and p >= ALPHA):
        return UNRESOLVED
    same_order = board[0] > board[1] if up else board[0] < board[1]
    return REPRODUCED if same_order else REVERSED


def counts(orderings: Sequence[Ordering]) -> dict[str, dict[str, int]]:
    """Metric -> verdict -> how many of its pairs got it, metrics in order of first pair."""
    table: dict[str, dict[str, int]] = {}
    for ordering in orderings:
        per_metric = table.setdefault(ordering.metric, dict.fromkeys(VERDICTS, 0))
        per_metric[ordering.verdict] += 1
    return table
