"""The native HRIR-DB: a plain shared library per platform and its ctypes binding (_hrirdb);
reached from the extension only through ``hrir/native.py``."""
