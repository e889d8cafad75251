"""The SATF method on numpy arrays (NOTES.md); never imports bpy.

Submodules: `groom` (strands from arrays, Curves data, .hair and .tfx),
`synthetic` (procedural grooms), `cluster` and `bspline` (clusters and their
generalized-cylinder fit), `shells` (layered shell meshes, HSVs, sector τ),
`db` (the native HRIR-DB), `db_cache` (its cache folder) and `tracer` (its
numpy reference), `scene` (camera and lights as arrays), `satf` (the on-line
maps), `shadow` (eq. 12), `global_shadow` (shadows through the hair),
`lighting` (eq. 8–11), `composite` (the CPU compositor, eq. 13–14), `effects`
(the effects planner), `reference` (the exact renderer), `accuracy` (the
presets the study measured).
"""
