"""Shared CLI plumbing: error handling, JSON output, argument types."""

import json
import math
import sys

import numpy as np

from ..errors import DelaycompError

__all__ = ["Parser", "UsageError", "run_handler", "print_json", "float_arg", "positive_float", "int_list", "float_list", "names_arg", "seeds_arg"]


class Parser(__import__("argparse").ArgumentParser):
    """ArgumentParser whose usage errors are one line on stderr, exit 2."""

    def error(self, message):
        print(f"{self.prog}: error: {message} (see --help)", file=sys.stderr)
        sys.exit(2)


class UsageError(Exception):
    """A user error on the command line: exit 2 with one line on stderr."""


def run_handler(parser, args):
    """Run ``args.func(args)``; map user errors to exit 2 and one stderr line."""
    from ..backends import TaskFailed

    try:
        rc = args.func(args)
    except TaskFailed as e:
        # a task that failed twice is a failure (1), not a usage error
        print(f"delaycomp {args.command}: error: {str(e).strip().splitlines()[0]}", file=sys.stderr)
        return 1
    except (UsageError, DelaycompError, FileNotFoundError, IsADirectoryError, PermissionError) as e:
        msg = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        print(f"delaycomp {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"delaycomp {args.command}: interrupted", file=sys.stderr)
        return 1
    except BrokenPipeError:
        # The reader went away (`delaycomp ... | head`): stop quietly, as Unix tools do.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    return 0 if rc is None else int(rc)


def _default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating,)):
        return float(o)
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.bool_,)):
        return bool(o)
    raise TypeError(f"not JSON serializable: {type(o).__name__}")


def print_json(obj):
    """Print ``obj`` as one JSON document on stdout (numpy types converted)."""
    print(json.dumps(obj, default=_default, indent=2))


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
