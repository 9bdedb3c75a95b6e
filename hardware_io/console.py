"""What the long-running commands (``ip3d rig``, ``ip3d bridge``) say while they run.

Both log through :mod:`logging` (loggers ``ip3d.rig`` and ``ip3d.bridge``) to standard
output, one line per record, each line starting with the component (``virtual rig:``,
``bridge:``): their output is the run's account, which the tests and ``make bench`` read.
``-v``/``--verbose`` adds the details (level DEBUG), ``-q``/``--quiet`` keeps only the
warnings (a stop that was not asked for, a tripped watchdog, a stalled process). Usage
errors are not logged: they are ``error: ...`` lines on standard error (the CLI
convention of ip3d/cli.py).
"""
from __future__ import annotations

import logging
import sys

from ip3d import progress

__all__ = ["add_verbosity_options", "configure_logging"]


def add_verbosity_options(parser) -> None:
    """``-v/--verbose`` and ``-q/--quiet`` on a subcommand's parser, for its log."""
    progress.add_options(parser,
                         verbose_help="also log the details (frames measured, sessions); default: progress and results",
                         quiet_help="log only warnings (stops not asked for, watchdog, stalls); default: progress and "
                                    "results")


def configure_logging(name: str, args) -> logging.Logger:
    """The logger ``name`` writing to standard output at the level ``args`` asks for.

    The handler is this logger's own (not the root's), so that a library user of
    :class:`~ip3d.hardware_io.bridge.Bridge` keeps their logging set-up; calling it again
    replaces the handler rather than doubling the lines.
    """
    logger = logging.getLogger(name)
    level = logging.DEBUG if getattr(args, "verbose", False) else (
        logging.WARNING if getattr(args, "quiet", False) else logging.INFO)
    logger.setLevel(level)
    for handler in list(logger.handlers):
        logger.removeHandler(handler)
    handler = logging.StreamHandler(sys.stdout)
    handler.setFormatter(logging.Formatter("%(message)s"))
    logger.addHandler(handler)
    logger.propagate = False
    return logger
