"""The `imlectl` command line: thin Typer apps over the library. No science here."""

from __future__ import annotations

import os
import sys

import typer

from imlectl.cli.console import print_error
from imlectl.cli.flags import message
from imlectl.errors import ImlectlError

HELP = """Real-time generative MPC with Implicit Maximum Likelihood Estimation.

Every --out must be absent, an empty folder, or an artifact of the kind the command writes, which is then
replaced atomically; never an input of the command, inside one or containing one, never a file or folder
without an imlectl manifest.json. A writer holds the lock .NAME.lock beside its --out: a second writer of
the same --out refuses. Every read verifies the sha256 of each file listed in the artifact's manifest. A
refused or bad input is one red line and exit code 2, with nothing touched (docs/artifacts.md).
"""

app = typer.Typer(
    name="imlectl",
    help=HELP,
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        from imlectl import __version__

        typer.echo(f"imlectl {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """Real-time generative MPC with Implicit Maximum Likelihood Estimation."""


def _register() -> None:
    from imlectl.cli import bench, data, diagnose, evaluate, export, report, serve, sweep, train, weights

    app.add_typer(data.app, name="data")
    app.add_typer(export.app, name="export")
    train.register(app)
    evaluate.register(app)
    report.register(app)
    weights.register(app)
    bench.register(app)
    diagnose.register(app)
    sweep.register(app)
    serve.register(app)


_register()


def main(argv: list[str] | None = None) -> None:
    """Console entry point: run the app, and turn an ImlectlError into one red line naming flags, not config keys
    (imlectl/cli/flags.py), and exit code 2; Ctrl-C into one line and exit code 130."""
    try:
        app(args=argv, prog_name="imlectl")
    except ImlectlError as exc:
        if os.environ.get("RANK", "0") == "0":  # under torchrun the ranks fail alike: rank 0 says why
            print_error(message(exc))
        sys.exit(2)
    except SystemExit as exc:
        if _interrupted(exc):  # typer turns Ctrl-C into a silent exit 130
            print_error("interrupted; nothing was written, the previous artifact (if any) is intact")
        raise
    except KeyboardInterrupt:
        print_error("interrupted; nothing was written, the previous artifact (if any) is intact")
        sys.exit(130)


def _interrupted(exc: BaseException) -> bool:
    """Whether a KeyboardInterrupt is among the exceptions that led to `exc`."""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, KeyboardInterrupt):
            return True
        seen = seen.__cause__ or seen.__context__
    return False
