"""Exceptions pdav raises for bad input and failed computations."""

from __future__ import annotations


class PdavError(Exception):
    """Base class: every error pdav raises on purpose derives from it."""


def short_repr(value: object, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters: a message echoes a value, never all of
    a 100 MB one."""
    text = repr(value)
    return text if len(text) <= limit else f"{text[: limit - 15]}... ({len(text)} chars)"


def short_path(path: object, limit: int = 48) -> str:
    """A file path for a one-line message: its tail from a separator, at most ``limit``
    characters (the file's own name always kept), so a deep path cannot push the message
    past its length."""
    text = str(path)
    if len(text) <= limit:
        return text
    tail = text[-limit:]
    cut = tail.find("/")
    name = text.rsplit("/", 1)[-1]
    return ".../" + (tail[cut + 1 :] if 0 <= cut < len(tail) - 1 else name)


class ParameterError(PdavError, ValueError):
    """A parameter broke a rule; the message names the field, the value and the rule."""

    def __init__(self, field: str, value: object, rule: str) -> None:
        self.field, self.value, self.rule = field, value, rule
        super().__init__(f"{field} = {short_repr(value)}: {rule}")

    def __reduce__(self):
        # rebuilt from its three parts: an error raised in a worker process reaches the
        # user as itself (the default pickles the one message and cannot call __init__)
        return (type(self), (self.field, self.value, self.rule))


class ScenarioError(PdavError, ValueError):
    """A scenario file could not be read: bad TOML, an unknown key or a wrong type."""


class IntegrationError(PdavError, RuntimeError):
    """The integrated state stopped being finite."""


class OutputError(PdavError, OSError):
    """Writing results failed (disk full, file too large, permission lost): exit code 1."""
