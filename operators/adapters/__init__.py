"""The Blender adapters, the bottom room of operators/: each reads one kind of
Blender data into hrir/'s plain objects or writes hrir/'s arrays back as Blender
data, and keeps no state between calls beyond caches of what it read. In:
the hair Curves (curves), the camera, lights and occluders (scene_read, over
the one walk of the scene's objects in scene_walk), the world (world_read), the
artist's Principled Hair (hair_material), the DB cache's folder and a scene's DB
settings (cache). Out: the shells' mesh objects (shell_mesh), their node
material (material), the source curves' render visibility (visibility); and
pipeline, a groom object through curves → Groom → clusters → shells with its
own settings. They read hrir/ and each other, never live/ (the session),
jobs/ (batch and farm) or the operators."""
