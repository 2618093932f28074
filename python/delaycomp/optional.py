"""Optional dependencies: one place that imports them and says how to install them.

Every lazy import of a dependency outside the default install goes through
:func:`require`; a missing one raises :class:`delaycomp.errors.MissingDependencyError`
whose message is one line naming the extra to install, e.g.
``reading ULog files needs pyulog: pip install 'delaycomp[logs]'``. The command
line prints that line and exits with status 2 (a setup error, not a crash).
"""

import importlib

from .errors import MissingDependencyError

__all__ = ["EXTRAS", "require", "hint"]

#: Top-level module -> (PyPI distribution, extra of delaycomp that installs it).
#: JSBSim is in the default install since 0.1 (the main job, ``delaycomp demo``,
#: needs it); the ``sim`` extra stays as an alias of it.
EXTRAS = {
    "jsbsim": ("jsbsim", "sim"),
    "pyulog": ("pyulog", "logs"),
    "pymavlink": ("pymavlink", "logs"),
    "pyarrow": ("pyarrow", "logs"),
    "h5py": ("h5py", "logs"),
}


def hint(module, purpose=None):
    """The one-line message for a missing ``module``, or None if it is not optional.

    Parameters
    ----------
    module : str
        Dotted module name; its top-level package is looked up in :data:`EXTRAS`.
    purpose : str, optional
        What needs it, e.g. ``"reading ULog files"``.

    Returns
    -------
    str or None
    """
    top = str(module).split(".")[0]
    if top not in EXTRAS:
        return None
    dist, extra = EXTRAS[top]
    what = f"{purpose} needs" if purpose else "this needs"
    return f"{what} {dist} (not installed): pip install 'delaycomp[{extra}]'"


def require(module, purpose=None):
    """Import and return optional ``module``, or raise a one-line install hint.

    Parameters
    ----------
    module : str
        Dotted module name, e.g. ``"pyulog"`` or ``"pyarrow.parquet"``.
    purpose : str, optional
        What needs it, for the message (``"reading ULog files"``).

    Returns
    -------
    module

    Raises
    ------
    MissingDependencyError
        If the module (or its top-level package) is not installed. It is an
        ``ImportError`` too, so ``except ImportError`` keeps working.
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        msg = hint(e.name or module, purpose) or hint(module, purpose)
        if msg is None:
            raise
        raise MissingDependencyError(msg, name=e.name) from None
