"""Exception hierarchy of clinterp.

Bad *arguments* raise the built-in :class:`ValueError` / :class:`TypeError` (as scipy does).
Everything else that can go wrong derives from :class:`ClinterpError` and carries its data as
attributes, so callers can react to it without parsing messages.
"""

from __future__ import annotations

from typing import Any

__all__ = [
    "ClinterpError",
    "DeviceCapabilityError",
    "FitError",
    "KernelBuildError",
    "ModelFileError",
    "NoOpenCLError",
    "OutsideDomainError",
]


class ClinterpError(Exception):
    """Base class of every clinterp-specific error.

    Errors pickle with their attributes (worker processes send them back to the caller: the
    many-files mode, Dask): the instance's ``__dict__`` travels beside the message.
    """

    def __reduce__(self) -> tuple[Any, ...]:
        return (_rebuild, (type(self), self.args, self.__dict__.copy()))


class NoOpenCLError(ClinterpError):
    """No OpenCL platform or device could be found (or the requested one does not exist)."""


class DeviceCapabilityError(ClinterpError):
    """The device lacks a capability the request needs (for example ``cl_khr_fp64``).

    Attributes
    ----------
    device : str
        Name of the device.
    capability : str
        The missing capability.
    """

    def __init__(self, message: str, *, device: str, capability: str) -> None:
        super().__init__(message)
        self.device = device
        self.capability = capability


class KernelBuildError(ClinterpError):
    """An OpenCL program failed to build.

    Attributes
    ----------
    source_name : str
        The kernel file (in ``kernels/``) that failed.
    options : list of str
        The build options that were passed to the compiler.
    log : str
        The compiler's build log.
    cause : Exception
        The exception raised by pyopencl.
    """

    def __init__(
        self, source_name: str, options: list[str], log: str, cause: Exception | None = None
    ) -> None:
        super().__init__(
            f"building kernels/{source_name} failed with options {options}:\n{log}"
        )
        self.source_name = source_name
        self.options = options
        self.log = log
        self.cause = cause


class FitError(ClinterpError, ValueError):
    """A least-squares fit is underdetermined or rank deficient.

    Attributes
    ----------
    n_samples : int
        Number of samples given.
    n_coefficients : int
        Number of unknown coefficients (per output component).
    rank : int or None
        Numerical rank of the design matrix, when it was computed.
    condition : float or None
        2-norm condition number of the design matrix, when it was computed.
    """

    def __init__(
        self,
        message: str,
        *,
        n_samples: int,
        n_coefficients: int,
        rank: int | None = None,
        condition: float | None = None,
    ) -> None:
        super().__init__(message)
        self.n_samples = n_samples
        self.n_coefficients = n_coefficients
        self.rank = rank
        self.condition = condition


class OutsideDomainError(ClinterpError, ValueError):
    """Points fell outside the evaluation domain and ``outside="raise"`` was requested.

    Attributes
    ----------
    count : int
        Number of points outside the domain.
    first_index : int
        Flat index of the first such point.
    """

    def __init__(self, message: str, *, count: int, first_index: int) -> None:
        super().__init__(message)
        self.count = count
        self.first_index = first_index


class ModelFileError(ClinterpError, ValueError):
    """A model file is truncated, corrupted, foreign or of an unsupported version.

    Attributes
    ----------
    path : str
        The file.
    reason : str
        What is wrong with it.
    """

    def __init__(self, path: Any, reason: str) -> None:
        super().__init__(f"cannot load model {path!s}: {reason}")
        self.path = str(path)
        self.reason = reason


def _rebuild(cls: type, args: tuple[Any, ...], state: dict[str, Any]) -> ClinterpError:
    """Unpickle a :class:`ClinterpError` without calling its keyword-only ``__init__``."""
    err: ClinterpError = Exception.__new__(cls)
    err.args = args
    err.__dict__.update(state)
    return err
