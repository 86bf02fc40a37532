"""Virtual rig: the real firmware ELF in simavr with emulated FCT3065 chips on its pins.

``harness/`` holds the C side (sensor model, UART capture, motion applied at exact cycles);
``rigproc`` runs it, ``protocol_sim`` is the ``sim://`` pySerial URL handler, ``pty`` bridges
it to a pseudo-terminal. The ELF and the harness are built by ``mousepose.firmware.build``.
"""

from pathlib import Path

HARNESS_DIR = Path(__file__).resolve().parent / "harness"
