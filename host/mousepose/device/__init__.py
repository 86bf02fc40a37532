"""Talking to a device: opening a port, the command/answer link (``link``), and checking a
device against protocol/spec.md (``conformance``)."""
