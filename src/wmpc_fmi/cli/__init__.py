"""The ``wmpc`` command line. Each sub-command lives in its own module and registers itself here.

A sub-command module defines ``register(subparsers)`` that adds its parser and sets ``func`` to a
callable ``func(args) -> int``. Modules are imported lazily by name so a missing optional part
(say, a solver that is not built yet) never breaks the other commands.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys

from ..errors import ConfigError, WmpcError

# sub-command name -> module under wmpc_fmi.cli
COMMANDS = {
    "track": "track",
    "lap": "lap",
    "fmu": "fmu",
    "export": "export",
    "mobo": "mobo",
    "catalog": "catalog",
    "rl": "rl",
    "sil": "sil",
    "pipeline": "pipeline",  # also registers "verify"
}


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """``--help`` states every option's default: help text that does not mention one gets ``(default: X)``.

    Options whose default is ``None`` or ``False`` say in their own text what happens without them.
    """

    def _get_help_string(self, action):
        text = action.help or ""
        if ("default" in text.lower() or not action.option_strings or action.default is None
                or action.default is False or action.default is argparse.SUPPRESS):
            return text
        return f"{text} (default: %(default)s)"


class UsageError(ConfigError):
    """A command line argparse refuses (a bad option value, a missing or unknown option).

    Attributes:
        prog: the (sub-)command it was parsing, e.g. ``wmpc lap``.
    """

    def __init__(self, message: str, prog: str):
        super().__init__(message)
        self.prog = prog


class WmpcArgumentParser(argparse.ArgumentParser):
    """The ``wmpc`` parser; its sub-command parsers (same class) use :class:`DefaultsHelpFormatter`.

    A refused command line raises :class:`UsageError` (the CLI's one input error, exit 2), its message
    ``--flag VALUE: what is wrong; valid: ...`` (the checks of :mod:`wmpc_fmi.cli.checks` give the text).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):
        m = re.fullmatch(r"argument ([^:]+): (.*)", message, re.S)
        if m:
            flags = m[1].split("/")
            flag = next((f for f in flags if f.startswith("--")), flags[0])
            message = f"{flag} {m[2]}"
        raise UsageError(" ".join(message.split()) + f" (see {self.prog} --help)", self.prog)


def one_line(message: str) -> str:
    """A (multi-line) error message as one line: a validator's list of problems joined with ``;``."""
    out = ""
    for line in (s.strip() for s in message.splitlines()):
        if line:
            out += (line if not out else (" " if out.endswith(":") else "; ") + line)
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = WmpcArgumentParser(prog="wmpc", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log at DEBUG level")
    sub = parser.add_subparsers(dest="command", required=True)
    for name, module in COMMANDS.items():
        try:
            mod = importlib.import_module(f"{__name__}.{module}")
        except ModuleNotFoundError as exc:
            if exc.name == f"{__name__}.{module}":
                continue  # this part is not part of the installed tree
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        print(f"{exc.prog}: error: {exc}", file=sys.stderr)
        return 2
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return int(args.func(args) or 0)
    except WmpcError as exc:
        print(f"wmpc {args.command}: error: {one_line(str(exc))}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"wmpc {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # `wmpc track info ... | head`: the reader left; not an error of ours
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
