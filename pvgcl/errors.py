"""Exceptions raised by pvgcl.

Every error a user can provoke with bad input is one of these, with a message
that names the problem; nothing deeper (``KeyError``, ``zipfile.BadZipFile``,
OpenCL build logs) escapes the public API.
"""


class PVGError(Exception):
    """Base class of all pvgcl errors."""


class PVGFormatError(PVGError, ValueError):
    """A ``.pvg`` file (or an in-memory description of one) is malformed."""


class InputError(PVGError, ValueError):
    """An input image, array or argument is unusable; the message says why."""


class DeviceError(PVGError, RuntimeError):
    """No usable OpenCL device, or the requested one does not exist."""
