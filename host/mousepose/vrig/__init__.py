"""Virtual rig: the real firmware ELF in simavr with modelled sensors on its pins.

``harness/`` holds the C side (sensor model, UART capture); :mod:`mousepose.vrig.build`
compiles it and the firmware. Today it runs the firmware smoke test; the virtual-rig issue
grows it into the full sensor emulator.
"""
