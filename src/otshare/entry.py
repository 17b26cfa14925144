"""The ``otshare`` console script: Ctrl-C handled from the first moment, then the command line.

Importing :mod:`otshare.cli` loads tyro and the configuration (about half a second); a Ctrl-C
then would end in a traceback. So the script installs the interrupt handler
(:mod:`otshare.interrupt`) first, imports the command line inside it, and ends a Ctrl-C during
that import with the same one line and exit status 130 as any other.
"""

from __future__ import annotations

import sys

__all__ = ["main"]


def main() -> int:
    """Entry point of the ``otshare`` console script."""
    from otshare.interrupt import install

    install()
    try:
        from otshare.cli import main as cli_main
    except KeyboardInterrupt:
        print("otshare: interrupted", file=sys.stderr)
        return 130
    return cli_main()


if __name__ == "__main__":
    sys.exit(main())
