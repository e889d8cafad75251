"""Which generated shells belong to which hair object.

Artists copy (Shift+D, Ctrl+C / Ctrl+V), append, link and rename hair objects,
and delete or unlink collections by hand. Whatever they did, each hair object
ends with its own shells or none, never touches another object's, and is never
left hidden in renders without shells.

The proof of ownership is the shells collection's `satf_owner` pointer: Blender
remaps it when the object and its collection are copied or appended together,
and leaves it on the original when only the object is copied (whose
`Object.satf` then still names the original's collection and groom key).
"""

import bpy

from ..adapters import material, shell_mesh, visibility
from . import online, session


def owner_of(collection):
    """The hair object a shells collection was made for (for collections made
    before owners were recorded: the one parent of its generated objects)."""
    owner = collection.satf_owner
    if owner is None:
        parents = {o.parent for o in collection.objects if shell_mesh.is_generated(o)}
        owner = parents.pop() if len(parents) == 1 else None
    return owner


def owns(source) -> bool:
    """Whether `source.satf.shells_collection` exists and was made for `source`."""
    collection = source.satf.shells_collection
    return collection is not None and owner_of(collection) == source


def _generated_children(source) -> list:
    return [o for o in source.children if shell_mesh.is_generated(o)]


def _show_source(source) -> None:
    """Undo what building shells did to the curves' render visibility."""
    visibility.restore(source)


_PENDING: set[str] = set()  # generated objects to delete once no modal operator runs


def _busy() -> bool:
    """A modal operator (the grab that follows Shift+D) may hold the objects."""
    wm = bpy.context.window_manager
    return any(len(getattr(w, "modal_operators", ())) for w in (wm.windows if wm else ()))


def _delete_pending():
    """Timer: delete the queued objects when nothing modal runs; else try again soon."""
    if _busy():
        return 0.25
    doomed = [bpy.data.objects[n] for n in sorted(_PENDING) if n in bpy.data.objects]
    _PENDING.clear()
    shell_mesh.remove_objects([o for o in doomed if shell_mesh.is_generated(o)])
    return None


def _delete(objects) -> None:
    """Delete generated objects now in the background and in scripts; in the UI after
    any running modal operator ends (deleting what a grab moves crashes it)."""
    if bpy.app.background or not objects:
        shell_mesh.remove_objects(objects)
        return
    _PENDING.update(o.name for o in objects)
    if not bpy.app.timers.is_registered(_delete_pending):
        bpy.app.timers.register(_delete_pending, first_interval=0.0)


def give_none(source) -> str:
    """A copy that carries another object's shells: point at none, forget the
    shared key, show the curves in renders again, and delete the copies of
    generated shells that were duplicated with it. The original is untouched."""
    _delete(_generated_children(source))
    source.satf.shells_collection = None
    source.satf.groom_key = ""
    _show_source(source)
    return f"'{source.name}' is a copy of another groom's object: no shells of its own yet (Build Hair Shells)"


def remove(source) -> bool:
    """Delete everything generated for `source`: its collection (if it owns one),
    shell objects parented to it wherever they were moved, its material, maps
    and light properties; show its curves in renders again. False if there was
    nothing to remove."""
    found = False
    if owns(source):
        shell_mesh.remove_shells(source)
        found = True
    orphans = _generated_children(source)
    if orphans:
        _delete(orphans)
        found = True
    if source.satf.groom_key:
        online.forget(source)
        found = True
    source.satf.shells_collection = None
    source.satf.groom_key = ""
    if found:
        _show_source(source)
    return found


def _material_of(source):
    """The material the source's own shell meshes use, if any."""
    collection = source.satf.shells_collection
    for obj in collection.objects if collection is not None else ():
        if shell_mesh.is_generated(obj) and obj.data.materials and obj.data.materials[0] is not None:
            return obj.data.materials[0]
    return None


def _rekey(source) -> str:
    """Give a groom that shares its key with another (both appended or pasted,
    each with its own collection) a key of its own, renaming its material and
    maps to match, so neither refreshes or removes the other's."""
    old, key = source.satf.groom_key, session.new_key()
    mat = _material_of(source)
    if mat is not None:
        mat.name = session.material_name(key)
        for node, name in material.image_nodes(mat, session.image_names(key)):
            if node.image is not None:
                node.image.name = name
        _own_fibre_image(mat, session.fibre_image_name(key))
        material.rekey(mat, old, key)
    source.satf.groom_key = key
    return f"'{source.name}' shared its groom key with another object: given its own"


def _own_fibre_image(mat, name: str) -> None:
    """The fibre slice image the material samples, under its new key's name: a
    copy of it where another material samples it too, so that refreshing one
    groom's appearance does not rewrite the other's (appended twice, the second
    kept the first's image name with ".001")."""
    image = material.fibre_image_of(mat)
    if image is None:
        return
    nodes = [n for n in mat.node_tree.nodes if n.bl_idname == "ShaderNodeTexImage" and n.image == image]
    shared = any(
        n.bl_idname == "ShaderNodeTexImage" and n.image == image
        for other in bpy.data.materials
        if other != mat and other.node_tree is not None
        for n in other.node_tree.nodes
    )
    if shared:
        image = image.copy()
        for node in nodes:
            node.image = image
    image.name = name


def _keeps_key(source) -> bool:
    """Of two grooms with one key, the one whose material has the key's own name."""
    mat = _material_of(source)
    return mat is not None and mat.name == session.material_name(source.satf.groom_key)


def reconcile() -> list[str]:
    """Repair what copying, appending and deleting by hand left, over every hair
    object of the file; returns a line per repair (for the log). Linked objects
    (read-only, from a library) are left as they are."""
    done = []
    sources = [o for o in bpy.data.objects if o.type == "CURVES" and o.library is None]
    for source in sources:
        s = source.satf
        if s.shells_collection is not None and not owns(source):
            done.append(give_none(source))
        elif s.shells_collection is None and (s.groom_key or _generated_children(source)):
            remove(source)  # its collection was deleted by hand
            done.append(f"'{source.name}': its shells collection was deleted; the rest of its shells removed")
        elif s.shells_collection is not None and s.shells_collection.satf_owner is None:
            s.shells_collection.satf_owner = source  # record what the parents said
    by_key = {}
    for source in sources:
        if owns(source) and source.satf.groom_key:
            by_key.setdefault(source.satf.groom_key, []).append(source)
    for group in by_key.values():
        keeper = next((o for o in group if _keeps_key(o)), group[0])
        done += [_rekey(o) for o in group if o != keeper]
    return done


def census() -> tuple[int, int]:
    """How many objects and collections the file has: reconcile runs when either changed."""
    return len(bpy.data.objects), len(bpy.data.collections)
