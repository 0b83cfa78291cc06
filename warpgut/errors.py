"""Errors that warpgut raises for bad input, for runs that go unstable, for outputs that cannot be written and for
runs stopped by the user. The command line maps each to its exit code (warpgut.cli: 2, 3, 2 and 130)."""


class InputError(ValueError):
    """A scene, material or parameter is invalid; raised before any compute, naming the problem."""


class InstabilityError(RuntimeError):
    """A run went unstable (non-finite values, particles leaving the domain, density far off).

    Attributes:
        time: simulated time [s] at which the check failed (in the settle of a meal run: the time into the settle).
        step: step index at which the check failed.
        report: the health figures that failed the check.
        phase: "run", or "settle" for a meal run's settle before t = 0 (warpgut.stomach.run).
    """

    def __init__(self, message: str, time: float = float("nan"), step: int = -1, report: dict | None = None,
                 phase: str = "run"):
        super().__init__(message)
        self.time = time
        self.step = step
        self.report = report or {}
        self.phase = phase


class OutputError(RuntimeError):
    """Writing a run's output failed or would fail (disk full, permissions, a folder gone): the run stopped, and the
    files keep every output up to the last complete one, which ``--resume`` continues from once the cause is gone.

    Attributes:
        path: the file being written (or the folder whose disk is full).
        time: simulated time [s] of the last complete output (NaN: none was written).
    """

    def __init__(self, message: str, path: str = "", time: float = float("nan")):
        super().__init__(message)
        self.path = path
        self.time = time


class RunInterrupted(KeyboardInterrupt):
    """A run stopped by Ctrl-C (SIGINT). Outputs are written whole or not at all, so the files keep every output up to
    the last one and ``--resume`` continues from it; the message says how far the run got.

    Attributes:
        time: simulated time [s] of the last complete output (NaN: none was written).
    """

    def __init__(self, message: str, time: float = float("nan")):
        super().__init__(message)
        self.time = time
