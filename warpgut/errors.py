"""Errors that warpgut raises for bad input and for runs that go unstable."""


class InputError(ValueError):
    """A scene, material or parameter is invalid; raised before any compute, naming the problem."""


class InstabilityError(RuntimeError):
    """A run went unstable (non-finite values, particles leaving the domain, density far off).

    Attributes:
        time: simulated time [s] at which the check failed.
        step: step index at which the check failed.
        report: the health figures that failed the check.
    """

    def __init__(self, message: str, time: float = float("nan"), step: int = -1, report: dict | None = None):
        super().__init__(message)
        self.time = time
        self.step = step
        self.report = report or {}
