"""Overrides (SPEC §10.1): ``--set KEY=VALUE`` and the merge of a config onto a preset.

KEY is a dotted path (``sensor.false_alarm``); VALUE is a TOML value (``0.001``,
``"line"``, ``[1, 2]``); a bare word that is not TOML is taken as a string. The result is
validated exactly like the same key in a file. When an override gives a table a different
``kind`` (a detection curve, say), it replaces that table whole: no stale ``mu_m`` of the
preset is merged into a ``kind = "table"`` curve.
"""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable
from typing import Any

from possearch.errors import ConfigError

#: a word taken as a string without quotes (``line``, ``data/mask.npy``, ``bayes-true:mcts``)
_BARE = re.compile(r"[^\s=\[\]{}\"'#,]+")
#: nesting deeper than this is refused (a config is a few levels deep)
MAX_DEPTH = 16


def parse_value(text: str) -> Any:
    """Exactly one TOML value, or the text itself when it is not one and is a plain word
    (``line`` -> ``"line"``: no spaces, ``=``, brackets, quotes, ``#`` or commas). Text
    that goes on after the value (``0.5\nzeta=0.1`` would
    parse as a TOML document of two keys) or holds a line break or control character is
    refused: a ``--set`` sets one value."""
    try:
        doc = tomllib.loads(f"v = {text}")
    except (tomllib.TOMLDecodeError, RecursionError):
        if not _BARE.fullmatch(text):
            raise ConfigError(
                "--set",
                "not one TOML value (a word without quotes may not hold spaces, line breaks, "
                "'=', brackets, quotes or '#')",
                text,
                'one TOML value, e.g. 0.5, "line" or [1, 2]',
            ) from None
        return text
    if set(doc) != {"v"}:
        raise ConfigError(
            "--set",
            "more than one TOML value (the text goes on after the value)",
            text,
            'exactly one TOML value, e.g. 0.5 or "line"',
        )
    return doc["v"]


def parse_set(item: str) -> tuple[list[str], Any]:
    """``KEY=VALUE`` -> (key path, value)."""
    path, value = split_set(item)
    return path, parse_value(value)


def split_set(item: str) -> tuple[list[str], str]:
    """``KEY=VALUE`` -> (key path, the value's text), the key checked."""
    key, sep, value = item.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigError("--set", "not KEY=VALUE", item, "a dotted key, '=', a TOML value")
    path = key.split(".")
    if len(path) > MAX_DEPTH or any(not part.strip() for part in path):
        raise ConfigError("--set", "not a dotted key", key, "like sensor.false_alarm")
    return [p.strip() for p in path], value.strip()


def sets_to_dict(items: Iterable[str]) -> dict[str, Any]:
    """Every ``--set`` as one nested table (later ones win)."""
    out: dict[str, Any] = {}
    for item in items:
        path, value = parse_set(item)
        node = out
        for i, part in enumerate(path[:-1]):
            nxt = node.setdefault(part, {})
            if not isinstance(nxt, dict):
                raise ConfigError("--set", "sets a key inside a value", ".".join(path[: i + 1]), "")
            node = nxt
        node[path[-1]] = value
    return out


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` onto ``base``, table by table; a new ``kind`` replaces its table whole."""
    out = dict(base)
    for k, v in over.items():
        old = out.get(k)
        if isinstance(v, dict) and isinstance(old, dict):
            if "kind" in v and v["kind"] != old.get("kind"):
                out[k] = dict(v)
            else:
                out[k] = merge(old, v)
        else:
            out[k] = v
    return out
