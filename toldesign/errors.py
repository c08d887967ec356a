"""Errors a user can act on: each names what is wrong and, where it can, how to fix it.

The core names its own parameters (`samples`, `x`, `held`, `problem.workspace.samples`), never
a command-line flag; the CLI maps them to its options. The CLI turns every `ToldesignError`
into one line on stderr and exit code 2; anything else escaping is a bug in toldesign.

Input that is valid but very likely not what was meant (a bare number likely meant in another
unit) is a `doubt`: a `Note` naming the field, or, within `strict()` (the CLI's `--strict`, a
problem file's `[options] strict = true`), an `InputError`.
"""

import contextlib
import contextvars
import warnings

__all__ = ["InfeasibleError", "InputError", "Note", "SolverError", "ToldesignError",
           "UnboundedError", "doubt", "install_hint", "is_strict", "strict"]


def install_hint(extra: str) -> str:
    """The pip command that adds an extra to this installation, for a missing-extra message.

    From a wheel or a release, ``pip install 'toldesign[plot]'``; installed from a checkout
    (editable, as the README's set-up does; pip's ``direct_url.json`` says so), or not
    installed at all, ``pip install -e '.[plot]'`` in that checkout: ``toldesign[plot]``
    there would fetch another toldesign from the package index.
    """
    import json  # here, not at import: only a missing extra needs them
    from importlib import metadata
    from urllib.parse import unquote, urlparse

    try:
        direct = json.loads(metadata.distribution("toldesign").read_text("direct_url.json")
                            or "{}")
    except (metadata.PackageNotFoundError, ValueError):
        direct = None  # not installed: run from a checkout
    if direct is not None and not direct.get("dir_info", {}).get("editable"):
        return f"pip install 'toldesign[{extra}]'"
    where = unquote(urlparse(direct["url"]).path) if direct and direct.get("url") else ""
    return f"pip install -e '.[{extra}]'" + (f" (in {where})" if where else " (in the checkout)")


class ToldesignError(Exception):
    """Base class of every error toldesign reports to its user."""


class InputError(ToldesignError, ValueError):
    """A problem file, option or argument is malformed; `field` names where.

    Also a `ValueError`, so that code expecting one from a bad argument catches it.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}" if field else message)


class InfeasibleError(ToldesignError):
    """The specification admits no joint tolerances (e.g. a lower bound breaks an envelope)."""


class UnboundedError(ToldesignError):
    """Some joint tolerance can grow without limit: no constrained row depends on it."""


class SolverError(ToldesignError):
    """The numerical solver failed on a problem that should be well posed."""


class Note(RuntimeWarning):
    """A deliberate notice to the user, e.g. that the kernels fall back to the CasADi VM.

    Issued with `warnings.warn`; the command line shows each as one line, `toldesign: note:
    ...`, and silences every other warning."""


_STRICT = contextvars.ContextVar("toldesign_strict", default=False)


@contextlib.contextmanager
def strict(on: bool = True):
    """Within it (if `on`), `doubt` refuses instead of noting; strictness once on stays on in
    nested blocks."""
    token = _STRICT.set(_STRICT.get() or on)
    try:
        yield
    finally:
        _STRICT.reset(token)


def is_strict() -> bool:
    """Whether `doubt` refuses here (within `strict()`)."""
    return _STRICT.get()


def doubt(field: str, message: str) -> None:
    """Say that input `field` is very likely not what was meant: a `Note` ("field: message"),
    or within `strict()` an `InputError(field, message)` that says strictness refused it."""
    if _STRICT.get():
        raise InputError(field, f"{message} (refused as strict: --strict or [options] strict)")
    warnings.warn(Note(f"{field}: {message}" if field else message), stacklevel=2)
