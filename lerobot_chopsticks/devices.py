"""What the simulated robot and the software teleoperators share as LeRobot devices."""

from __future__ import annotations


class NothingToCalibrate:
    """Mixin (put before ``Robot``/``Teleoperator``): no calibration, no motor configuration."""

    @property
    def is_calibrated(self) -> bool:
        return True

    def calibrate(self) -> None:
        """Nothing to do: there are no motors to calibrate."""

    def configure(self) -> None:
        """Nothing to do: there are no motors to configure."""
