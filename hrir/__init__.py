"""The SATF method on numpy arrays (NOTES.md); never imports bpy.

Submodules: `db` (the native HRIR-DB), `tracer` (its numpy reference), `groom`
(strands from arrays, Curves data, .hair and .tfx), `cluster` (clusters and their
generalized-cylinder fit), `bspline` (the splines of that fit), `demo` (the main job).
"""
