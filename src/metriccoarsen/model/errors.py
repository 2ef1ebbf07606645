"""Exception hierarchy of metriccoarsen.

Every error the library raises on purpose derives from :class:`MetricCoarsenError`.
Errors caused by bad input also derive from :class:`ValueError`, so callers that
only know the builtins can still catch them. The CLI turns :class:`InputError`
(and ValueError subclasses of ours) into exit code 2 with one line on stderr.
"""

from __future__ import annotations


class MetricCoarsenError(Exception):
    """Base class of every error raised on purpose by metriccoarsen."""


class InputError(MetricCoarsenError, ValueError):
    """Bad input: a file, a mesh or a parameter that cannot be used."""


class MeshFormatError(InputError):
    """A mesh file that cannot be parsed (truncated, malformed, unsupported).

    The message names the file and, where known, the line or element.
    """

    def __init__(self, message: str, *, path: str | None = None, line: int | None = None):
        where = ""
        if path is not None:
            where = f"{path}"
            if line is not None:
                where += f":{line}"
            where += ": "
        super().__init__(where + message)
        self.path = path
        self.line = line


class UnsupportedFormatError(InputError):
    """A file extension or content that no reader or writer handles."""


class InvalidMeshError(InputError):
    """A mesh whose arrays are inconsistent: bad indices, NaN coordinates,
    repeated nodes in a cell, empty mesh, unknown cell type."""


class ParameterError(InputError):
    """An option with a bad value; the message names the parameter."""


class CoarseningError(MetricCoarsenError):
    """The coarsening engine reached a state it cannot continue from."""
