"""Errors that users see: one line, naming the key, the value and the rule."""

from __future__ import annotations

from typing import Any


class PossearchError(Exception):
    """Base class of the errors possearch reports to users (CLI exit code 2)."""


class ConfigError(PossearchError):
    """A configuration value is wrong.

    Formats as ``<key>: <what is wrong> (got <value>; expected <rule>)``, then ``, at
    <where>`` when it is known (a sweep point, say); the CLI prints it behind ``error: ``.
    """

    def __init__(
        self, key: str, what: str, got: object = None, expected: str = "", where: str = ""
    ) -> None:
        key = key if key.isprintable() and key else repr(key)
        what = " ".join(what.split())  # always one line
        self.key = key
        self.what = what
        self.got = got
        self.expected = expected
        self.where = where
        tail = f" (got {_show(got)}; expected {expected})" if expected else ""
        at = f", at {where}" if where else ""
        super().__init__(f"{key}: {what}{tail}{at}")


class ExperimentError(PossearchError):
    """An experiment directory or database cannot be used as asked."""


def load_entry_point(ep: Any) -> Any:
    """``ep.load()`` of an installed package's entry point; its failure (the package broken,
    or not installed whole) is one line naming the group, the name and the target."""
    try:
        return ep.load()  # type: ignore[attr-defined]
    except Exception as exc:  # noqa: BLE001 - whatever the package raises: one line
        where = (
            f"{getattr(ep, 'group', '?')} {getattr(ep, 'name', '?')} = {getattr(ep, 'value', '?')}"
        )
        raise ConfigError("entry point", f"{where} cannot be loaded ({type(exc).__name__}: "
                          f"{exc})") from None  # fmt: skip


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."
