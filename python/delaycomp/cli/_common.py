"""Shared CLI plumbing: error handling, JSON output, argument types."""

import json
import math
import sys


from ..errors import DelaycompError

__all__ = ["Parser", "UsageError", "run_handler", "print_json", "float_arg", "positive_float", "int_list", "float_list", "names_arg", "seeds_arg",
           "json_text", "write_json", "deprecated_alias", "check_output_file", "check_output_dir", "print_table",
           "warn_once", "quiet_on_closed_pipe"]


class Parser(__import__("argparse").ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr, exit 2.

    Old spellings of options registered with :func:`deprecated_alias` are
    rewritten to the new ones before parsing (each with a note on stderr), so
    they stay out of ``--help`` and every check of the new option applies.
    """

    def error(self, message):
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)

    def parse_known_args(self, args=None, namespace=None):
        """Parse as argparse does, after replacing deprecated option spellings."""
        aliases = getattr(self, "_dc_aliases", None)
        if aliases:
            args = _rewrite_aliases(self.prog, list(sys.argv[1:] if args is None else args), aliases)
        return super().parse_known_args(args, namespace)


def _rewrite_aliases(prog, args, aliases):
    out = []
    for i, a in enumerate(args):
        if a == "--":  # everything after is positional
            return out + args[i:]
        old, eq, value = a.partition("=")
        if old in aliases:
            new = aliases[old]
            print(f"{prog}: note: {old} is deprecated and will be removed in a future release; use {new}",
                  file=sys.stderr)
            a = new + eq + value
        out.append(a)
    return out


def deprecated_alias(parser, old, new):
    """Accept ``old`` as a hidden, deprecated spelling of option ``new`` of ``parser``.

    Parameters
    ----------
    parser : Parser
        The (sub)command parser that has ``new``.
    old : str
        The old option string, e.g. ``"--delay"``.
    new : str
        The option it stands for, e.g. ``"--delay-s"``; the note on stderr names it.
    """
    if not hasattr(parser, "_dc_aliases"):
        parser._dc_aliases = {}
    parser._dc_aliases[old] = new


class UsageError(Exception):
    """A user error on the command line: exit 2 with one line on stderr."""


def run_handler(parser, args):
    """Run ``args.func(args)``; map user errors to exit 2 and one stderr line."""
    from ..backends import TaskFailed

    try:
        rc = _with_warnings_once(args)
    except TaskFailed as e:
        # a task that failed twice is a failure (1), not a usage error
        print(f"delaycomp {args.command}: error: {str(e).strip().splitlines()[0]}", file=sys.stderr)
        return 1
    except (UsageError, DelaycompError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"delaycomp {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as e:
        # an optional dependency imported without delaycomp.optional.require: the same one line
        from ..optional import hint

        msg = hint(e.name or "")
        if msg is None:
            raise
        print(f"delaycomp {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"delaycomp {args.command}: interrupted", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # The reader went away (`delaycomp ... | head`): stop quietly, as Unix tools do.
        _stdout_to_devnull()
        return 0
    return 0 if rc is None else int(rc)


def _with_warnings_once(args):
    # Warnings that reach the command (a library's, a reader's) are said once each on
    # stderr, in the CLI's words, with a count: never as Python's "file:line: UserWarning".
    import warnings

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", UserWarning)
        try:
            return args.func(args)
        finally:
            if caught:
                warn_once(args.command, caught)


def _stdout_to_devnull():
    # Later writes and the interpreter's final flush must not fail again.
    import os

    try:
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor (stdout replaced, e.g. under pytest)
        pass


def quiet_on_closed_pipe(run):
    """Call ``run()`` and flush stdout; a reader that went away (``| head``) ends
    the command quietly with status 0 instead of a traceback or status 1/120.

    Parameters
    ----------
    run : callable
        Returns the exit status.

    Returns
    -------
    int
    """
    try:
        rc = run()
        sys.stdout.flush()
        return rc
    except SystemExit:  # argparse's --help or a usage error: its text may meet a closed pipe too
        try:
            sys.stdout.flush()
        except BrokenPipeError:
            _stdout_to_devnull()
        raise
    except BrokenPipeError:
        _stdout_to_devnull()
        return 0


def _numpy():
    # JSON output meets numpy values only where numpy is loaded: the CLI's start
    # (`--help`, `design mcfarland`) does not import it for the writer's sake
    return sys.modules.get("numpy")


def _default(o):
    np = _numpy()
    if np is None:
        raise TypeError(f"not JSON serializable: {type(o).__name__}")
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def _strict(o):
    """``o`` with every non-finite float as None and numpy values as Python ones."""
    if isinstance(o, dict):
        return {(_strict(k) if not isinstance(k, str) else k): _strict(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_strict(v) for v in o]
    np = _numpy()
    if np is None:
        if isinstance(o, float):
            return o if math.isfinite(o) else None
        return o
    if isinstance(o, np.ndarray):
        return _strict(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        x = float(o)
        return x if math.isfinite(x) else None
    return o


def json_text(obj, indent=2):
    """``obj`` as strict JSON text: the one rule of every ``--json`` and JSON file the CLI writes.

    NaN and +-inf (undefined or unbounded values, e.g. the phase margin of an
    unstable loop) become ``null``; numpy arrays and scalars become lists and
    numbers. The text parses with any strict JSON parser (no bare ``NaN``).

    Parameters
    ----------
    obj : object
        dicts, lists, tuples, numbers, strings, None, numpy arrays and scalars.
    indent : int or None
        As for ``json.dumps``.

    Returns
    -------
    str
    """
    return json.dumps(_strict(obj), default=_default, indent=indent, allow_nan=False)


def print_json(obj):
    """Print ``obj`` as one strict JSON document on stdout (:func:`json_text`)."""
    print(json_text(obj))


def write_json(path, obj):
    """Write ``obj`` to ``path`` as strict JSON (:func:`json_text`), with a final newline."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(json_text(obj) + "\n")


def check_output_file(path, option="-o"):
    """UsageError unless ``path`` can be a file the command writes: its directory
    exists (nothing is created on the user's behalf) and it is not a directory."""
    import os

    if not path:
        return
    if os.path.isdir(path):
        raise UsageError(f"{option} {path}: is a directory; give a file name")
    d = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(d):
        raise UsageError(f"{option} {path}: directory {d} does not exist")


def check_output_dir(path, option="-o"):
    """UsageError unless ``path`` is a directory or can be created as one: it is not
    a file, and its parent exists (one level is created, never a whole tree)."""
    import os

    if os.path.exists(path) and not os.path.isdir(path):
        raise UsageError(f"{option} {path}: exists and is not a directory")
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        raise UsageError(f"{option} {path}: directory {parent} does not exist")


def print_table(table, file=None):
    """Print a rich ``table``: drawn for a terminal, plain text when piped.

    On a terminal rich draws it at the terminal's width. Piped or redirected, the
    table has no box characters, no colour and no width limit (no cell is cut),
    and lines carry no trailing blanks, so that ``grep``, ``awk`` and files get
    text.
    """
    from rich import box
    from rich.console import Console

    out = sys.stdout if file is None else file
    if out.isatty():
        Console(file=out).print(table)
        return
    # the title on a line of its own (rich would wrap it to the table's width), a header
    # rule of ASCII dashes, and no other lines
    title, table.title = table.title, None
    table.box = box.Box("    \n    \n -- \n    \n    \n    \n    \n    \n", ascii=True) if table.show_header else None
    con = Console(file=out, width=100_000, no_color=True, color_system=None, highlight=False,
                  emoji=False, markup=False)
    with con.capture() as cap:
        con.print(table)
    lines = [ln.rstrip() for ln in cap.get().splitlines()]
    text = "\n".join(lines).strip("\n")
    out.write((f"{title}\n" if title else "") + text + "\n\n")


def warn_once(command, messages):
    """Print each distinct warning once on stderr, with how many times it came.

    Parameters
    ----------
    command : str
        The subcommand, for the prefix (``delaycomp COMMAND: warning: ...``).
    messages : iterable of str or warnings.WarningMessage
    """
    from collections import Counter

    counts = Counter(str(getattr(m, "message", m)) for m in messages)
    for text, n in counts.items():
        more = f" ({n} times)" if n > 1 else ""
        print(f"delaycomp {command}: warning: {text}{more}", file=sys.stderr)


def float_arg(text):
    """argparse type: a finite float; ``K*pi`` or ``Kpi`` (e.g. ``6*pi``) is accepted too."""
    t = text.strip().lower().replace(" ", "")
    scale = 1.0
    if t.endswith("pi"):
        t, scale = t[:-2].rstrip("*") or "1", math.pi
    try:
        x = float(t) * scale
    except ValueError:
        raise UsageErrorArg(f"not a number: {text!r}") from None
    if not math.isfinite(x):
        raise UsageErrorArg(f"not finite: {text!r}")
    return x


def positive_float(text):
    """argparse type: a finite float > 0."""
    x = float_arg(text)
    if x <= 0:
        raise UsageErrorArg(f"must be > 0: {text!r}")
    return x


def float_list(text):
    """argparse type: comma-separated finite floats."""
    return [float_arg(t) for t in text.split(",") if t.strip()]


def int_list(text):
    """argparse type: comma-separated integers."""
    try:
        return [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise UsageErrorArg(f"not a comma-separated list of integers: {text!r}") from None


def names_arg(text, known, option, what="name"):
    """Comma-separated names for ``option``, each one of ``known`` (UsageError otherwise)."""
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in known]
    if bad:
        raise UsageError(f"{option}: unknown {what} {bad[0]!r}; known: {', '.join(known)}")
    if not names:
        raise UsageError(f"{option}: give at least one {what}")
    return names


def seeds_arg(text, option="--seeds"):
    """Comma-separated integer seeds for ``option``, at least one (UsageError otherwise)."""
    try:
        seeds = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        raise UsageError(f"{option}: not a comma-separated list of integers: {text!r}") from None
    if not seeds:
        raise UsageError(f"{option}: give at least one seed")
    return seeds


import argparse as _argparse  # noqa: E402

UsageErrorArg = _argparse.ArgumentTypeError
