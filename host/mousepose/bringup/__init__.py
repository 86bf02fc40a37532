"""A robot's first session: the bring-up check (``doctor``) and a rig file from two guided
pushes (``mounts``); ``watch`` reads a live device while the user pushes the robot."""
