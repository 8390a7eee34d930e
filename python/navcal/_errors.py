"""navcal's exceptions: every error of the native module is one of these, with the message
``navcal`` (the CLI) prints for the same input (file, line and column where there is one)."""


class NavcalError(Exception):
    """Base class of every navcal error."""


class InputError(NavcalError, ValueError):
    """Bad input: an observation, camera or calibration file (or columns) that cannot be
    used; the message names the file (or ``<DataFrame>``, ``<dict>`` …), line and column."""


class ConfigError(NavcalError, ValueError):
    """A bad option value or combination (the checks of ``navcal calibrate``'s flags,
    docs/spec.md §9)."""


class SolveError(NavcalError):
    """A solve that failed (singular normal equations, a row that cannot be evaluated)."""


class NotConverged(NavcalError):
    """A stage stopped at its iteration cap: ``verdict`` says which and what to try,
    ``calibration`` is the unconverged result (``allow_unconverged=True`` returns it)."""

    def __init__(self, message, core=None):
        super().__init__(message)
        self.calibration = None
        self.verdict = None
        if core is not None:
            from navcal import Calibration

            self.calibration = Calibration(core)
            self.verdict = self.calibration.verdict


class NotRepresentable(NavcalError, ValueError):
    """An export format cannot hold the calibration to the tolerance asked for (a SIP order,
    OpenCV's five coefficients); the message states the fit residual in pixels."""
