"""The ``otshare`` command line.

Sub-commands are plain functions whose docstrings are their ``--help`` (parsed by tyro). A user
mistake in a value (raised as ``ValueError`` by the library) ends in a one-line ``otshare: error:``
message and exit status 2; parse errors (unknown option, wrong type) are tyro's own message, also
exit status 2; neither prints a traceback.
"""

from __future__ import annotations

import json as json_module
import sys
from typing import Callable

import tyro

from otshare import __version__


def toy(json: bool = False, n_projections: int = 20_000, seed: int = 0) -> None:
    """Thesis Table 4.1: WD, SWD and Sinkhorn (reg 0.1, 1, 10) between the toy agents 1-2, 1-3, 1-1.

    Builds the three grid agents' state distributions exactly (thesis Fig. 4.1) and prints our
    values beside the thesis's with the relative difference.

    Args:
        json: Print the table as JSON instead of a formatted table.
        n_projections: Random directions for the SWD column (Monte-Carlo error ~0.3% at 20000).
        seed: Seed of the SWD directions.
    """
    from otshare.ot.toy import COLUMNS, toy_table

    rows = toy_table(n_projections=n_projections, seed=seed)
    if json:
        print(json_module.dumps([r.as_dict() for r in rows], indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table(title="Thesis Table 4.1: OT distances between the toy agents' state distributions")
    for col in ("pair", "metric", "ours", "thesis", "rel. diff", "converged"):
        table.add_column(col, justify="left" if col in ("pair", "metric") else "right")
    for row in rows:
        for i, col in enumerate(COLUMNS):
            rel = row.relative_difference[col]
            table.add_row(
                row.pair if i == 0 else "",
                col,
                f"{row.ours[col]:.6f}",
                f"{row.thesis[col]:.6f}",
                "n/a (thesis 0)" if rel is None else f"{100 * rel:+.2f}%",
                "yes" if row.converged[col] else "NO",
                end_section=i == len(COLUMNS) - 1,
            )
    console = Console()
    console.print(table)
    console.print(
        "WD: exact W_1, Manhattan cost. SWD: SW_1, Euclidean projections. Sinkhorn: <P, M> of the "
        "entropic plan, K = exp(-M/reg), Manhattan cost. Why the self-pair differs: docs/ot.md."
    )


COMMANDS: dict[str, Callable[..., None]] = {"toy": toy}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``otshare`` console script."""
    try:
        tyro.extras.subcommand_cli_from_dict(
            COMMANDS,
            prog="otshare",
            description=f"otshare {__version__}: multi-task RL with experience sharing weighted by "
            "optimal-transport distances.",
            args=argv,
        )
    except (ValueError, FileNotFoundError, FileExistsError) as err:
        print(f"otshare: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("otshare: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
