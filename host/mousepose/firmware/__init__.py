"""Building and uploading the firmware: the ELF for `mousepose flash` and the virtual rig."""
