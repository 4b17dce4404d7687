"""Which implementation of each FMU a run uses: ``python`` (the default) or ``c`` (the C twin).

An implementation choice is written ``python``, ``c``, or per role
``vehicle=c,controller=python,sync=c`` (a role not named is ``python``), as
``auvsync run --impl`` and ``auvsync.run(..., impl=...)`` take it;
:func:`parse_impl` turns it into one choice per role.  The C FMUs sit in the
``c/`` subfolder of the FMU folder (``c/fmi3/`` for FMI 3; see
:mod:`.cfmu.package`) under the Python FMUs' model identifiers.
"""

from __future__ import annotations

#: the implementations, and the roles of the FMUs of a run
IMPLS = ("python", "c")
ROLES = ("vehicle", "controller", "sync")


def parse_impl(text) -> dict:
    """role -> "python" or "c" from ``python``, ``c``, a dict, or ``role=impl,...``.

    A ValueError says what is wrong, for the caller to prefix with the option's name.
    """
    if isinstance(text, dict):
        items = list(text.items())
    else:
        text = "python" if text is None else str(text).strip()
        if text in IMPLS:
            return dict.fromkeys(ROLES, text)
        items = []
        for part in text.split(","):
            role, sep, impl = part.partition("=")
            if not sep:
                raise ValueError(f"{part.strip()!r} is neither {' nor '.join(IMPLS)} nor role=impl "
                                 f"(roles {', '.join(ROLES)})")
            items.append((role.strip(), impl.strip()))
    out = dict.fromkeys(ROLES, "python")
    for role, impl in items:
        if role not in ROLES:
            raise ValueError(f"unknown role {role!r} (roles: {', '.join(ROLES)})")
        if impl not in IMPLS:
            raise ValueError(f"{role}={impl!r}: must be one of {', '.join(IMPLS)}")
        out[role] = impl
    return out


def describe(choice: dict) -> str:
    """The short form of a choice: ``python``, ``c`` or ``vehicle=c,controller=python,sync=c``."""
    values = set(choice.values())
    if len(values) == 1:
        return values.pop()
    return ",".join(f"{role}={choice[role]}" for role in ROLES)
