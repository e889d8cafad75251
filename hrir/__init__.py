"""The SATF method on numpy arrays (NOTES.md); never imports bpy.

Submodules: `db` (the native HRIR-DB), `tracer` (its numpy reference).
"""
