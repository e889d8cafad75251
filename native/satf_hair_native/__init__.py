"""The native HRIR-DB; reached from Python only through ``hrir/db.py``."""
