"""The writers' registry, under its 0.3 name: :mod:`possearch.writers` (a leaf, so that the
reports and the mission outputs both register writers without importing each other)."""

from __future__ import annotations

from possearch.writers import (
    KINDS,
    StudyOutput,
    Writer,
    register_writer,
    unregister_writer,
    write_extra,
    writers,
)

__all__ = ["KINDS", "StudyOutput", "Writer", "register_writer", "unregister_writer",
           "write_extra", "writers"]  # fmt: skip
