"""The names a problem file chooses among, apart from the numerics behind them: the command
line offers them (its --help, its choices) without importing numpy."""

__all__ = ["SEMANTICS"]

SEMANTICS: tuple[str, ...] = ("worst-case", "paper", "abs-bound", "statistical")
