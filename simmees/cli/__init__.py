"""``simmees <verb>``: the command-line interface (docs/cli.md).

Each module holds a group of verbs, their parsers beside their handlers: :mod:`.generate`
(``demo``, ``generate``, ``merge``, ``scenes``), :mod:`.data` (``verify``, ``stats``,
``splits``, ``export``, ``objects``, ``config``), :mod:`.evaluation` (``check-submission``,
``evaluate``, ``baseline``, ``leaderboard``), :mod:`.learning` (``train``, ``predict``, ``select``),
:mod:`.studies` (``ablation``, ``show``,
``corner-cases``, ``view``). Library code logs; these modules print.
"""

from __future__ import annotations

import argparse
import errno
import logging
import os
import sys
from collections.abc import Sequence

from simmees.cli import data, evaluation, generate, learning, studies
from simmees.cli.common import CliError

__all__ = ["CliError", "build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    from simmees import __version__

    parser = argparse.ArgumentParser(prog="simmees", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"simmees {__version__}")
    parser.add_argument("-v", "--verbose", action="store_true",
                        help="simmees' debug log (other libraries stay at warnings)")
    parser.add_argument("-q", "--quiet", action="store_true", help="no progress bars")
    sub = parser.add_subparsers(dest="verb", required=True)
    for group in (generate, data, evaluation, learning, studies):
        group.add_parsers(sub)
    return parser


#: errnos of a file operation that no retry fixes (with any other ``OSError`` that names a
#: file, a one-line error naming the file)
_WRITE_ERRNOS = (errno.ENOSPC, errno.EDQUOT, errno.EACCES, errno.EPERM, errno.EROFS)


def configure_logging(verbose: bool) -> None:
    """simmees' loggers at INFO (DEBUG with ``-v``; ``$SIMMEES_LOG_LEVEL``, e.g. ``WARNING``,
    overrides both); every other library's at WARNING, so ``-v`` shows simmees' debug lines,
    not trimesh's or h5py's."""
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    level: int | str = logging.DEBUG if verbose else logging.INFO
    env = os.environ.get("SIMMEES_LOG_LEVEL", "").strip().upper()
    if env:
        if not isinstance(logging.getLevelName(env), int):
            raise CliError(f"SIMMEES_LOG_LEVEL={env!r} is not a log level; use DEBUG, INFO, "
                           "WARNING, ERROR or CRITICAL (or unset it)")
        level = env
    logging.getLogger("simmees").setLevel(level)


def _quiet_broken_pipe() -> None:
    """stdout's reader went away (``simmees objects list | head``): point stdout at /dev/null
    so the interpreter's last flush does not print a second ``BrokenPipeError``."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass


def main(argv: Sequence[str] | None = None) -> int:
    """Run one verb; user errors print one line and return 2, Ctrl-C returns 130."""
    from simmees.config import ConfigError
    from simmees.generation.run.errors import GenerateError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        configure_logging(args.verbose)
        return int(args.func(args) or 0)
    except (CliError, ConfigError, GenerateError) as exc:
        print(f"simmees {args.verb}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"simmees {args.verb}: interrupted; rerun to resume", file=sys.stderr)
        return 130
    except BrokenPipeError:
        _quiet_broken_pipe()
        return 141  # 128 + SIGPIPE, what a shell reports for a writer killed by the pipe
    except OSError as exc:  # the environment's fault (a full disk, a read-only folder)
        if exc.errno not in _WRITE_ERRNOS and exc.filename is None:
            raise
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"simmees {args.verb}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
