"""What every FABCO command line shares: flags from config dataclasses and one runner.

- :func:`add_config_arguments` adds one ``--flag`` per field of a config dataclass (its type,
  default and ``metadata["help"]``), so a default lives in the config next to the code it
  configures and nowhere else; :func:`config_from_args` builds the config back from the parsed
  arguments.
- :func:`run_cli` parses and runs a command with the exit status every FABCO CLI shares:
  0 success, 1 a runtime failure (one line ``PROG: error: ...`` on stderr; the traceback too
  with ``--debug`` or ``FABCO_DEBUG=1``), 2 a usage error (argparse's, or :class:`UsageError`
  raised by the command).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import traceback
import types
import typing
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

EXIT_OK, EXIT_FAILURE, EXIT_USAGE = 0, 1, 2
DEBUG_ENV = "FABCO_DEBUG"
"""Environment variable that, set to 1, makes a failing CLI print its traceback."""


class UsageError(Exception):
    """A command-line argument that cannot be used (exit status 2)."""


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def _strip_optional(annotation: Any) -> Any:
    """``X | None`` -> ``X``; anything else unchanged."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return annotation


def add_config_arguments(
    parser: argparse.ArgumentParser,
    config: type,
    only: Sequence[str] | None = None,
) -> None:
    """Add a ``--field-name`` argument to ``parser`` for each field of the dataclass ``config``
    (``only``: these fields, in this order).

    Type, default and help come from the field: ``metadata["help"]`` (required for a flag),
    ``metadata["choices"]``; a ``bool`` becomes ``--name/--no-name``, a fixed-length tuple
    takes that many values, ``X | None`` takes an ``X``; an ``int`` is a count (>= 1,
    :func:`positive_int`) except a ``seed`` or a field with ``metadata["minimum"] = 0``
    (>= 0). A field without a default is a required flag. The help shows the default.
    """
    hints = typing.get_type_hints(config)
    fields = {f.name: f for f in dataclasses.fields(config)}
    for name in only if only is not None else list(fields):
        field = fields[name]
        if "help" not in field.metadata:
            raise TypeError(f"{config.__name__}.{name} has no metadata['help'] for its flag")
        text = field.metadata["help"].replace("%", "%%")
        kwargs: dict[str, Any] = {"help": text, "dest": name}
        if field.default is not dataclasses.MISSING:
            kwargs["default"] = field.default
            kwargs["help"] += " (default: %(default)s)"
        elif field.default_factory is not dataclasses.MISSING:
            kwargs["default"] = field.default_factory()
            kwargs["help"] += " (default: %(default)s)"
        else:
            kwargs["required"] = True
        annotation = _strip_optional(hints[name])
        if annotation is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(annotation) is tuple:
            items = typing.get_args(annotation)
            if not items or Ellipsis in items:
                kwargs.update(nargs="+", type=items[0] if items else str)
            else:
                kwargs.update(nargs=len(items), type=items[0])
            kwargs["metavar"] = name.upper()
        elif annotation is int:
            zero = name == "seed" or field.metadata.get("minimum") == 0
            kwargs["type"] = non_negative_int if zero else positive_int
        else:
            kwargs["type"] = annotation
        if "choices" in field.metadata:
            kwargs["choices"] = field.metadata["choices"]
        parser.add_argument(_flag(name), **kwargs)


def config_from_args(config: type, args: argparse.Namespace, **values: Any) -> Any:
    """An instance of the dataclass ``config`` from the fields ``args`` holds (the others keep
    their defaults), with ``values`` on top; tuple fields get tuples."""
    hints = typing.get_type_hints(config)
    kwargs: dict[str, Any] = {}
    for field in dataclasses.fields(config):
        if hasattr(args, field.name):
            value = getattr(args, field.name)
            if isinstance(value, list) and typing.get_origin(_strip_optional(hints[field.name])):
                value = tuple(value)
            kwargs[field.name] = value
    return config(**{**kwargs, **values})


def _debug_flags(parser: argparse.ArgumentParser, top: bool = True) -> None:
    """``--debug`` on ``parser`` and on each of its subcommands (before or after the
    subcommand's name); a parser that has it already is left as it is."""
    if "--debug" in parser._option_string_actions:
        return
    parser.add_argument(
        "--debug",
        action="store_true",
        default=False if top else argparse.SUPPRESS,
        help=f"print the traceback of a failure (or set {DEBUG_ENV}=1)",
    )
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for sub in dict.fromkeys(action.choices.values()):
                _debug_flags(sub, top=False)


def _one_line(err: BaseException) -> str:
    """The error's message on one line; prefixed by its type unless it is a ``ValueError``
    or a :class:`UsageError` (whose messages say what is wrong on their own)."""
    text = " ".join(str(err).split())
    if text and isinstance(err, ValueError | UsageError):
        return text
    return f"{type(err).__name__}: {text}" if text else type(err).__name__


def run_cli(
    parser: argparse.ArgumentParser,
    command: Callable[[argparse.Namespace], int | None],
    argv: Sequence[str] | None = None,
) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``) with ``parser`` and run ``command`` on the
    arguments; return the exit status (0 success or ``command``'s own status, 1 a failure,
    2 a usage error) instead of raising. Adds ``--debug`` to the parser (and its subcommands).
    Error lines start with the program and, with subcommands (``dest="command"``), the
    subcommand's name.
    """
    _debug_flags(parser)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exit_:  # --help (0) or a usage error (2), already printed
        return exit_.code if isinstance(exit_.code, int) else EXIT_USAGE
    debug = args.debug or os.environ.get(DEBUG_ENV, "") not in ("", "0")
    prog = " ".join(filter(None, (parser.prog, getattr(args, "command", None))))
    try:
        status = command(args)
    except UsageError as err:
        if debug:
            traceback.print_exc()
        print(f"{prog}: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # the CLI's contract: one line and exit 1, whatever failed
        if debug:
            traceback.print_exc()
        print(f"{prog}: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_FAILURE
    return EXIT_OK if status is None else int(status)


def _int_at_least(minimum: int) -> Callable[[str], int]:
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be an integer >= {minimum}, got {text!r}"
            ) from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be an integer >= {minimum}, got {value}")
        return value

    return parse


positive_int = _int_at_least(1)
"""An ``argparse`` type: an integer >= 1 (``--episodes -3`` is a usage error naming -3)."""
non_negative_int = _int_at_least(0)
"""An ``argparse`` type: an integer >= 0 (a seed)."""


def follow_link(path: str | Path, what: str) -> Path:
    """``path``, or the folder a symbolic link at ``path`` points to: what a command writes
    lands in that folder, and undoing a failed first write empties the folder, never removes
    the link. A dangling link is refused naming ``path`` (writing through it would fail on a
    temporary path the user never gave)."""
    path = Path(path)
    if not path.is_symlink():
        return path
    if not path.exists():
        raise ValueError(
            f"{what} {path} is a symbolic link to {os.readlink(path)}, which does not exist"
        )
    return path.resolve()


def check_output_dir(path: str | Path, what: str = "output folder") -> Path:
    """``path`` as a ``Path`` after checking, before any work, that it can be written: it is
    a folder or absent, and its nearest existing ancestor is a writable folder. Raises
    ``ValueError`` naming ``what`` and the path otherwise."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ValueError(f"{what} {path} is a file, not a folder")
    existing = path
    while not existing.exists():
        existing = existing.parent
    if not existing.is_dir():
        raise ValueError(f"{what} {path}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ValueError(f"{what} {path} is not writable ({existing} is read-only for this user)")
    return path
