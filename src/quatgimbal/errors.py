"""The errors quatgimbal raises on purpose.

Every one carries a message meant for the user: it names the file, key, joint or servo
involved and says what to do. The CLI prints ``QuatgimbalError`` messages on one line
without a traceback and exits non-zero.
"""


class QuatgimbalError(Exception):
    """Base class of every error that the CLI reports as a plain message."""


class ConfigError(QuatgimbalError, ValueError):
    """A gimbal config or trajectory file is malformed (names file, key path, expectation)."""


class ReachabilityError(QuatgimbalError, ValueError):
    """An orientation needs a joint angle outside that joint's limits."""


class SingularityError(QuatgimbalError, ValueError):
    """A Jacobian is singular where an exact answer was asked for."""


class LogFormatError(QuatgimbalError, ValueError):
    """An orientation log cannot be read (names the file and the line or message index)."""


class BackendError(QuatgimbalError, RuntimeError):
    """A backend (simulator or servos) cannot be opened or has stopped working."""


class ServoTimeout(BackendError):
    """A servo did not answer after the configured retries."""


class ServoFault(BackendError):
    """A servo latched a hardware error (overload, overheating, input voltage, ...)."""


class MissingDependency(QuatgimbalError, ImportError):
    """An optional extra is needed; the message says which ``pip install`` fixes it."""


class RecordError(QuatgimbalError):
    """A record folder cannot be written: it holds an earlier record, or another run is writing it."""
