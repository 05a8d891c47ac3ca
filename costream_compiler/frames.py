"""Resolve frame references of a Scene Summary to world poses.

A reference is ``world``, a scene frame id, an object id, or ``<object>.<part>`` where the
part is one of the object's grasps or affordances. Scene frames may be defined relative to
other frames; a cycle among them is an error naming the frames involved.
"""

from __future__ import annotations

from collections.abc import Callable

from costream_compiler.errors import Diagnostic, SourceLocation
from costream_compiler.ref_suggest import suggest_part
from costream_compiler.schema.scene import Scene, SceneObject
from costream_plan.se3 import SE3


class FrameResolver:
    """World poses of every frame reference in one scene (memoised)."""

    def __init__(self, scene: Scene) -> None:
        self.scene = scene
        self.objects: dict[str, SceneObject] = {o.id: o for o in scene.objects}
        self.frames = {f.id: f for f in scene.frames}
        self._cache: dict[str, SE3] = {"world": SE3.identity()}

    def valid_refs(self) -> list[str]:
        refs = ["world", *self.frames]
        for o in self.scene.objects:
            refs.append(o.id)
            refs.extend(f"{o.id}.{p.id}" for p in [*o.grasps, *o.affordances])
        return refs

    def check(
        self, ref: str, where: SourceLocation | None, allow_tcp: bool = False
    ) -> Diagnostic | None:
        """A diagnostic if ``ref`` names nothing, else None."""
        if allow_tcp and ref == "tcp":
            return None
        obj_id, _, part = ref.partition(".")
        if part:
            obj = self.objects.get(obj_id)
            if obj is None:
                return Diagnostic(
                    f"reference '{ref}' names unknown object '{obj_id}'",
                    where,
                    choices=sorted(self.objects),
                    code="unknown-ref",
                    given=obj_id,
                )
            parts = [p.id for p in [*obj.grasps, *obj.affordances]]
            if part not in parts:
                return Diagnostic(
                    f"object '{obj_id}' has no grasp or affordance '{part}'",
                    where,
                    choices=parts,
                    code="unknown-ref",
                    given=part,
                    suggested=suggest_part(part, [*obj.grasps, *obj.affordances]),
                )
            return None
        if ref in self.objects or ref in self.frames or ref == "world":
            return None
        return Diagnostic(
            f"unknown frame '{ref}'",
            where,
            choices=(["tcp"] if allow_tcp else []) + self.valid_refs(),
            code="unknown-ref",
            given=ref,
        )

    def find_cycle(self) -> list[str] | None:
        """The first cycle among scene frames' parents, or None."""
        state: dict[str, int] = {}

        def visit(fid: str, stack: list[str]) -> list[str] | None:
            if state.get(fid) == 1:
                return [*stack[stack.index(fid) :], fid]
            if state.get(fid) == 2:
                return None
            state[fid] = 1
            parent = self.frames[fid].parent.partition(".")[0]
            if parent in self.frames:
                cyc = visit(parent, [*stack, fid])
                if cyc:
                    return cyc
            state[fid] = 2
            return None

        for fid in self.frames:
            cyc = visit(fid, [])
            if cyc:
                return cyc
        return None

    def pose(self, ref: str) -> SE3:
        """``T_W_ref``. References must have been checked first."""
        if ref in self._cache:
            return self._cache[ref]
        obj_id, _, part = ref.partition(".")
        if part:
            obj = self.objects[obj_id]
            p = next(x for x in [*obj.grasps, *obj.affordances] if x.id == part)
            T = self.pose(obj_id) @ p.pose.to_se3()
        elif ref in self.objects:
            T = self.objects[ref].pose.to_se3()
        else:
            f = self.frames[ref]
            T = self.pose(f.parent) @ f.pose.to_se3()
        self._cache[ref] = T
        return T

    def part_in_object(self, ref: str) -> SE3:
        """``T_obj_part`` for ``<object>.<part>`` (identity for a bare object id)."""
        obj_id, _, part = ref.partition(".")
        if not part:
            return SE3.identity()
        obj = self.objects[obj_id]
        p = next(x for x in [*obj.grasps, *obj.affordances] if x.id == part)
        return p.pose.to_se3()


LocateFn = Callable[[tuple[str | int, ...]], SourceLocation]
