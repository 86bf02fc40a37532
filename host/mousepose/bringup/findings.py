"""What a bring-up check found (``doctor``, its gyro checks)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Finding:
    level: str  # "ok", "warn", "FAIL"
    text: str

    def line(self) -> str:
        return f"{self.level:<5} {self.text}"
