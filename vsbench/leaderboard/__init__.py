"""Leaderboards, rendered from the results of suite cells (this package reads vsbench.suites;
nothing there reads back)."""

# The formats ``vsbench leaderboard publish`` writes; ``render`` has one renderer each.
FORMATS = ("md", "csv", "json", "tex", "html", "png")
