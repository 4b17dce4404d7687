"""Scenario data back to TOML text, for each campaign run's scenario file (``tomllib`` reads TOML but cannot write it).

The writer is tomli-w (in the ``campaign`` extra), the companion of the
parser ``tomllib`` came from.  For what ``tomllib.loads`` gives back from a
scenario (tables, arrays of tables, lists, strings, booleans, integers and
floats, also nan and inf) ``tomllib.loads(dumps(d)) == d`` holds: floats are
written with ``repr``, and strings as TOML basic strings, with every
character TOML needs escaped (quote, backslash, control characters, DEL)
and the rest, emoji and other characters beyond the Basic Multilingual
Plane included, as UTF-8.  (Our own writer used to write strings as JSON,
whose surrogate-pair escapes of such characters are not valid TOML: a
scenario with an emoji in its description failed every campaign run.)
"""

from __future__ import annotations

import tomli_w


def dumps(data: dict) -> str:
    """TOML text for ``data`` (a dict as ``tomllib.loads`` returns it); TypeError for a value TOML cannot hold."""
    return tomli_w.dumps(data)
