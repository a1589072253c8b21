"""Errors that name the setting at fault and what it accepts."""

from __future__ import annotations


class SettingError(ValueError):
    """A setting has a value outside its allowed range.

    The message names the setting, the value given and the allowed range, so a user can fix
    the input without reading the source.
    """

    def __init__(self, name: str, value: object, allowed: str, hint: str = "") -> None:
        self.name = name
        self.value = value
        self.allowed = allowed
        msg = f"setting '{name}' = {value!r} is not allowed: expected {allowed}"
        if hint:
            msg += f" ({hint})"
        super().__init__(msg)


class SimulationError(RuntimeError):
    """A run-time check failed (NaN, buffer overflow, unstable time step).

    The message names the step, the particle where known and the setting to change.
    """
