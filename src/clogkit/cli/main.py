"""Entry point of the ``clogkit`` command.

Each subcommand lives in its own module of this package and exposes a click command (or
group) named ``command``; :data:`SUBCOMMANDS` lists them. Subcommand modules import their
heavy dependencies inside the command body, so ``clogkit --help`` stays fast.

User errors (:class:`clogkit.errors.ClogkitError`, bad options) print one line on stderr
and exit with status 2; ``--debug`` shows the traceback instead. Notes
(:class:`clogkit.errors.ClogkitWarning`, e.g. input that was skipped) print one
``clogkit: note: ...`` line each and do not change the exit status.

Messages go through :mod:`logging` (the ``clogkit`` logger, see
:mod:`clogkit.progress`). Every command, and the group itself, takes ``-q/--quiet``
(errors only: no progress, no notes; results on stdout are kept) and ``-v/--verbose``
(also ``clogkit: time: STAGE 1.23 s`` lines, the time each stage took).
"""

from __future__ import annotations

import importlib
import re
import sys
import warnings

import click

from clogkit._version import __version__
from clogkit.errors import ClogkitError, ClogkitWarning

#: Subcommand modules under ``clogkit.cli``, each defining ``command``.
SUBCOMMANDS = [
    "info",
    "rheo",
    "sweep",
    "render",
    "simulate",
    "pclog",
    "softness",
    "collapse",
    "plot",
    "detect",
    "hopper",
    "analyze",
    "demo",
    "validate",
    "review",
    "report",
]

EXIT_USER_ERROR = 2


def _set_verbosity(ctx: click.Context, param: click.Parameter, value: bool) -> None:
    if not value:
        return
    from clogkit.progress import configure_logging

    level = -1 if param.name == "quiet" else 1
    root = ctx.find_root()
    chosen = root.meta.get("clogkit.verbosity", 0)
    if chosen and chosen != level:
        raise click.UsageError("-q/--quiet and -v/--verbose cannot be used together", ctx=ctx)
    root.meta["clogkit.verbosity"] = level
    configure_logging(level)


def verbosity_options() -> list[click.Option]:
    """The ``-q/--quiet`` and ``-v/--verbose`` options every command gets."""
    common = {"is_flag": True, "expose_value": False, "is_eager": True}
    return [
        click.Option(
            ["-q", "--quiet"],
            callback=_set_verbosity,
            help="Errors only: no progress, no notes.",
            **common,
        ),
        click.Option(
            ["-v", "--verbose"],
            callback=_set_verbosity,
            help="Also print the time each stage took.",
            **common,
        ),
    ]


def with_verbosity(command: click.Command) -> click.Command:
    """Add :func:`verbosity_options` to ``command`` (and, for a group, to every
    subcommand), once."""
    if not any(p.name in ("quiet", "verbose") for p in command.params):
        command.params.extend(verbosity_options())
    if isinstance(command, click.Group):
        for sub in command.commands.values():
            with_verbosity(sub)
    return command


class _LazyGroup(click.Group):
    """A group whose subcommands are imported only when listed or invoked."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(name.replace("_", "-") for name in SUBCOMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        module_name = cmd_name.replace("-", "_")
        if module_name not in SUBCOMMANDS:
            return None
        module = importlib.import_module(f"clogkit.cli.{module_name}")
        return with_verbosity(module.command)


@click.group(cls=_LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", "-V", prog_name="clogkit")
@click.option("--debug", is_flag=True, help="Show full tracebacks for errors.")
@click.option(
    "-q",
    "--quiet",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_set_verbosity,
    help="Errors only: no progress, no notes (also after the command name).",
)
@click.option(
    "-v",
    "--verbose",
    is_flag=True,
    expose_value=False,
    is_eager=True,
    callback=_set_verbosity,
    help="Also print the time each stage took.",
)
@click.pass_context
def cli(ctx: click.Context, debug: bool) -> None:
    """clogkit: clogging of soft particles in 2D hoppers.

    Analyse hopper videos, fit rheometer data, simulate the bubble model, validate the
    analysis on synthetic videos and compare experiments with simulations.
    """
    ctx.ensure_object(dict)
    ctx.obj["debug"] = debug
    if not debug:
        # every unreadable video becomes one clogkit error line; FFmpeg's own complaints
        # ("moov atom not found") would only repeat it (set before any video is opened,
        # and inherited by the Dask worker processes started later)
        from clogkit.io.video import quiet_decoder_logs

        quiet_decoder_logs()


def _one_line(message: str) -> str:
    return " ".join(str(message).split())


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (0 ok, 1 a check failed, 2 a user error)."""
    from clogkit.progress import configure_logging, logger

    args = sys.argv[1:] if argv is None else list(argv)
    # the logger as the caller had it comes back afterwards (main may run inside a program)
    saved = (logger.level, list(logger.handlers), logger.propagate)
    configure_logging(0)  # progress and notes, until -q or -v says otherwise
    try:
        return _main(args)
    finally:
        logger.setLevel(saved[0])
        logger.handlers[:] = saved[1]
        logger.propagate = saved[2]


def _main(args: list[str]) -> int:
    from clogkit.progress import logger

    with warnings.catch_warnings():
        show_others = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, ClogkitWarning):
                logger.warning("%s", _one_line(message))
            else:
                show_others(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        # shown even where warnings are errors (pytest, -W error): a note is not a failure
        warnings.simplefilter("default", ClogkitWarning)
        return _run(args)


#: Library parameters that messages name (``"scale must be positive"``, ``"... (by=COL)"``);
#: the CLI shows each as the command's flag (``--scale``, ``--by COL``) where it has one.
FLAG_PARAMETERS = (
    *("scale", "at_n", "roi", "diameter", "top", "frames", "by", "sample_dir"),
    *("dt", "out_dir", "w_over_d", "spring_constant", "sensitivity", "step"),
    *("strain_convention", "allow_auxetic", "look"),
)


def _invoked(args: list[str]) -> click.Command:
    """The (sub)command that ``args`` invoke (the group itself if none)."""
    command: click.Command = cli
    for word in args:
        if word.startswith("-"):
            continue
        if not isinstance(command, click.Group) or command.get_command(None, word) is None:
            break
        command = command.get_command(None, word)
    return command


def as_flag(message: str, command: click.Command) -> str:
    """A library message naming parameters (:data:`FLAG_PARAMETERS`), with each name as
    the command's flag: a first word ``"at_n must be ..."`` → ``"--at-n must be ..."``,
    the keyword form ``"(by=series)"`` → ``"(--by series)"`` anywhere, and a switch
    ``"allow_auxetic=True"`` → ``"--allow-auxetic"``.

    A name stays as it is where ``command`` has no such parameter."""
    flags, switches = {}, set()
    for p in command.params:
        long = [o for o in getattr(p, "opts", ()) if o.startswith("--")]
        # a parameter is known by its Python name and by its flag's words
        for name in [p.name] + [o[2:].replace("-", "_") for o in long]:
            if name in FLAG_PARAMETERS and long:
                flags.setdefault(name, long[0])
                if getattr(p, "is_flag", False):
                    switches.add(name)
    word = message.split(" ", 1)[0]
    if word in flags:
        message = flags[word] + message[len(word) :]
    message = re.sub(
        r"\b([a-z][a-z0-9_]*)=True\b",
        lambda m: flags[m[1]] if m[1] in switches else m[0],
        message,
    )
    return re.sub(
        r"\b([a-z][a-z0-9_]*)=(?=\S)",
        lambda m: flags[m[1]] + " " if m[1] in flags else m[0],
        message,
    )


def _run(args: list[str]) -> int:
    from clogkit.progress import stage

    debug = "--debug" in args
    name = next((a for a in args if not a.startswith("-")), "clogkit")
    try:
        # Without standalone mode click returns ctx.exit()'s code instead of raising.
        with stage(f"clogkit {name} (whole command)"):
            status = cli.main(args=args, prog_name="clogkit", standalone_mode=False)
    except click.exceptions.Exit as exc:
        return exc.exit_code
    except click.exceptions.Abort:
        click.echo("clogkit: aborted", err=True)
        return 130
    except click.UsageError as exc:
        if debug:
            raise
        command = exc.ctx.command_path if exc.ctx is not None else "clogkit"
        click.echo(f"{command}: error: {_one_line(exc.format_message())}", err=True)
        return EXIT_USER_ERROR
    except click.ClickException as exc:
        if debug:
            raise
        click.echo(f"clogkit: error: {_one_line(exc.format_message())}", err=True)
        return exc.exit_code
    except ClogkitError as exc:
        if debug:
            raise
        message = as_flag(_one_line(str(exc)), _invoked(args))
        click.echo(f"clogkit: error: {message}", err=True)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        click.echo("clogkit: interrupted", err=True)
        return 130
    return status if isinstance(status, int) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
