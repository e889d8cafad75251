"""bpy tier: a bounded fuzzer over .blend-level operations. Random sequences of
build, duplicate (alone or with its shells), rename, remove, delete or unlink
the shells collection by hand and append, with the ownership invariants checked
after every step: each hair object owns its shells or has none, no two share a
collection or a groom key, no generated object is left without its owner, no
hair is hidden in renders without shells. (Undo needs a window: headless
`ed.undo` refuses to run, so undo is not among the steps.)"""

import pytest

bpy = pytest.importorskip("bpy")

from hypothesis import HealthCheck, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule  # noqa: E402

from hrir import synthetic  # noqa: E402

pytestmark = [pytest.mark.bpy, pytest.mark.slow]


def hair_objects():
    return [o for o in bpy.data.objects if o.type == "CURVES"]


def activate(obj):
    """The object alone selected and active, as a click in the viewport leaves it."""
    bpy.ops.object.select_all(action="DESELECT")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


class BlendOperations(RuleBasedStateMachine):
    def __init__(self):
        super().__init__()
        from satf_hair.operators.adapters.curves import object_from_groom

        bpy.ops.wm.read_homefile(app_template="")
        self.saved = 0
        hair = object_from_groom(bpy.context, synthetic.scalp_groom(60, 6, seed=1), "Hair")
        bpy.context.view_layer.update()
        activate(hair)
        assert bpy.ops.satf.build_clusters() == {"FINISHED"}  # every sequence starts from a groom with shells

    def pick(self, index):
        grooms = [o for o in hair_objects() if o.name in bpy.context.view_layer.objects]
        return grooms[index % len(grooms)] if grooms else None

    @rule(i=st.integers(0, 7))
    def build(self, i):
        obj = self.pick(i)
        if obj is not None:
            activate(obj)
            assert bpy.ops.satf.build_clusters() == {"FINISHED"}

    @rule(i=st.integers(0, 7), with_shells=st.booleans())
    def duplicate(self, i, with_shells):
        obj = self.pick(i)
        if obj is None:
            return
        activate(obj)
        if with_shells and obj.satf.shells_collection is not None:
            for o in obj.satf.shells_collection.objects:
                if o.name in bpy.context.view_layer.objects:
                    o.select_set(True)
        assert bpy.ops.object.duplicate() == {"FINISHED"}

    @rule(i=st.integers(0, 7), name=st.sampled_from(["Hair", "Fringe", "Bangs ü", "x" * 60]))
    def rename(self, i, name):
        obj = self.pick(i)
        if obj is not None:
            obj.name = name

    @rule(i=st.integers(0, 7))
    def remove(self, i):
        obj = self.pick(i)
        if obj is not None:
            activate(obj)
            assert bpy.ops.satf.remove_shells() in ({"FINISHED"}, {"CANCELLED"})

    @rule(i=st.integers(0, 7), unlink=st.booleans())
    def delete_collection_by_hand(self, i, unlink):
        obj = self.pick(i)
        coll = obj.satf.shells_collection if obj is not None else None
        if coll is None or coll.name not in bpy.data.collections:
            return
        if unlink:
            for parent in [bpy.context.scene.collection, *bpy.data.collections]:
                if coll.name in parent.children:
                    parent.children.unlink(coll)
        else:
            bpy.data.collections.remove(coll)

    @precondition(lambda self: self.saved < 2)
    @rule()
    def append_a_copy(self):
        """Save, append every hair object of the file into it again (twins with one key)."""
        import tempfile

        path = tempfile.mktemp(suffix=".blend")
        bpy.ops.wm.save_as_mainfile(filepath=path, copy=True)
        names = [o.name for o in hair_objects()]
        for name in names[:2]:
            bpy.ops.wm.append(directory=f"{path}/Object/", filename=name)
        self.saved += 1

    @invariant()
    def ownership_holds(self):
        from satf_hair.operators.live import ownership, session

        bpy.context.view_layer.update()  # the handlers see what the step did
        keys, collections = {}, {}
        for obj in hair_objects():
            coll = obj.satf.shells_collection
            if coll is None:
                assert not obj.hide_render and obj.visible_camera, f"{obj.name} hidden in renders without shells"
                continue
            assert ownership.owns(obj), f"{obj.name} points at {coll.name}, made for another"
            assert coll.name not in collections, f"{obj.name} and {collections.get(coll.name)} share {coll.name}"
            collections[coll.name] = obj.name
            key = obj.satf.groom_key
            assert key and key not in keys, f"{obj.name} and {keys.get(key)} share the key {key!r}"
            keys[key] = obj.name
            assert session.material_name(key) in bpy.data.materials
        for obj in bpy.data.objects:
            if "satf_cluster" in obj:
                owner = obj.parent
                assert owner is not None and ownership.owns(owner), f"{obj.name}: shells without an owner"
                assert obj.name in owner.satf.shells_collection.objects


@pytest.mark.usefixtures("addon")
def test_blend_operations_keep_every_groom_its_own():
    run = BlendOperations.TestCase
    run.settings = settings(
        max_examples=12,
        stateful_step_count=10,
        deadline=None,
        suppress_health_check=list(HealthCheck),
        derandomize=True,
        database=None,
    )
    run().runTest()
