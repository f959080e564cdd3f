"""The record generators by kind: which module writes and derives each kind of record.

Every generator module has ``generate(task) -> GenResult`` and ``derive(record) -> Example`` and a
``DERIVE_VERSION`` (``GENERATOR_VERSION`` for the rigid one) that changes when what a record means changes:
:mod:`contact_net.core.synthesis.rigid` for ``"rigid"``, :mod:`contact_net.core.synthesis.deformable` for its ``KINDS``.
"""

from __future__ import annotations

from types import ModuleType

from contact_net.core.example import Example
from contact_net.core.record import Record
from contact_net.core.synthesis import deformable, rigid


def generator_module(kind: str) -> ModuleType:
    """The generator module of a record kind; KeyError for an unknown kind."""
    if kind == "rigid":
        return rigid
    if kind in deformable.KINDS:
        return deformable
    raise KeyError(f"no generator for record kind {kind!r}")


def derive_version(kind: str) -> str:
    module = generator_module(kind)
    return str(getattr(module, "DERIVE_VERSION", getattr(module, "GENERATOR_VERSION", "unversioned")))


def derive_record(record: Record) -> Example:
    """The :class:`Example` of a record, by its kind's generator (no cache)."""
    return generator_module(record.kind).derive(record)
