"""The ``curvskel`` command line: parse arguments, call the API, write outputs.

No algorithm lives here (see :mod:`curvskel.core.pipeline`). The commands live in the
``_cli_<idea>.py`` modules beside this one (:mod:`curvskel._cli_analyze`: ``analyze`` and
``sweep``; ``_cli_sequence``; ``_cli_batch``; ``_cli_report``; ``_cli_simulate``:
``simulate`` and ``evaluate``; ``_cli_demo``; ``_cli_watch``; ``_cli_warmup``), the options
they share in :mod:`curvskel._cli_options`; this module gathers them into one group and
runs it (:func:`main`, :func:`console`).
"""

from __future__ import annotations

import os
import sys

import click

from ._cli_analyze import analyze_command, sweep_command
from ._cli_batch import batch_command
from ._cli_demo import demo_command
from ._cli_options import EXIT_USAGE, _interrupted, _last_resort
from ._cli_report import report_command
from ._cli_sequence import sequence_command
from ._cli_simulate import evaluate_command, simulate_command
from ._cli_warmup import warmup_command
from ._cli_watch import watch_command
from ._version import __version__

__all__ = ["main", "cli"]

#: Every command of the group (``curvskel --help`` lists them by name).
COMMANDS = [
    analyze_command,
    batch_command,
    demo_command,
    evaluate_command,
    report_command,
    sequence_command,
    simulate_command,
    sweep_command,
    warmup_command,
    watch_command,
]


@click.group(context_settings={"help_option_names": ["-h", "--help"]}, commands=COMMANDS)
@click.version_option(__version__, prog_name="curvskel")
def cli():
    """Find and measure deformations on mostly flat surfaces in 3-D point clouds."""


def main(argv=None) -> int:
    """Entry point of the ``curvskel`` console script; returns the exit status."""
    from ._terminal import terminal
    from .errors import CurvskelError

    with terminal():
        return _main(argv, CurvskelError)


def _main(argv, CurvskelError) -> int:
    try:
        cli.main(args=argv, prog_name="curvskel", standalone_mode=False)
    except (
        click.exceptions.Abort,
        KeyboardInterrupt,
    ) as exc:  # Abort: click's form of a Ctrl-C (SIGTERM's too)
        return _interrupted(exc)
    except click.ClickException as exc:
        # one line, like every other error (click's own form is usage, hint and message)
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        click.echo(f"curvskel: error: {_one_line(exc.format_message())}{hint}", err=True)
        return exc.exit_code
    except (CurvskelError, ValueError, TypeError, ImportError) as exc:
        click.echo(f"curvskel: error: {_one_line(exc)}", err=True)
        return EXIT_USAGE
    except Exception as exc:  # MemoryError, OSError, or a library's error wrapping a Ctrl-C it got
        return _last_resort(exc)
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def _one_line(message) -> str:
    from .errors import one_line

    return one_line(message)


def console() -> None:  # pragma: no cover - the installed script
    from ._startup import freeze_imports

    freeze_imports(sys.argv[1:])
    # A command may compile for the next (_first_run)
    os.environ.setdefault("CURVSKEL_BACKGROUND_WARMUP", "1")
    sys.exit(main())


if __name__ == "__main__":  # pragma: no cover
    console()
