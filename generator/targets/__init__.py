"""Targets: the cores' profiles and cross-compilation, the emulator, the sizing report and the
processor-in-the-loop runs of the firmware examples."""
