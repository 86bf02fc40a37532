"""Local PlatformIO platform for mousepose: Debian's avr-gcc, no registry (see platform.json)."""

from platformio.public import PlatformBase


class MouseposeavrPlatform(PlatformBase):
    pass
