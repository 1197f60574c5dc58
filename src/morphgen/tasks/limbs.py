"""Whether a body's joints sit on the limbs they join: the geometry behind ``testing.check_joints``.

A hinge joins two limbs, so its anchor must lie on (inside or on the surface of) a geom of the body
it moves and on one of that body's parent, in the pose the model is built in. A morphology edit that
moves a body but not its joint, or a joint but not its body, breaks this: the ankle hangs in the air
ahead of the shin or behind the heel, and the simulator still runs it without a word.
"""

from __future__ import annotations

from typing import Any

import numpy as np

MUJOCO_TOLERANCE, BOX2D_TOLERANCE = 1e-9, 1e-6
"""How far outside a limb's surface (in the simulator's length unit) an anchor may sit: float64
rounding in MuJoCo; Box2D keeps its shapes' vertices in float32."""


def gaps(env: Any) -> tuple[dict[str, tuple[float, float]], float]:
    """Per joint of ``env`` (unwrapped, reset): how far its anchor lies outside the nearest geom of
    each of the two bodies it joins (child, parent), <= 0 where it is on them; and the simulator's
    tolerance for that. MuJoCo and Box2D."""
    if hasattr(env, "model") and hasattr(env, "data"):
        return _mujoco_gaps(env.model), MUJOCO_TOLERANCE
    if hasattr(env, "joints"):
        return _box2d_gaps(env.joints), BOX2D_TOLERANCE
    raise TypeError(f"{type(env).__name__} is neither a MuJoCo nor a Box2D environment")


def _mujoco_gaps(model: Any) -> dict[str, tuple[float, float]]:
    import mujoco

    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)  # at qpos0: the pose the model file builds
    out = {}
    for j in range(model.njnt):
        if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_HINGE:
            continue
        child = int(model.jnt_bodyid[j])
        parent = int(model.body_parentid[child])
        if parent == 0:
            continue  # a root hinge joins the body to the world, not to a limb
        anchor = data.xanchor[j]
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        out[name] = (_body_gap(model, data, child, anchor), _body_gap(model, data, parent, anchor))
    return out


def _body_gap(model: Any, data: Any, body: int, point: np.ndarray) -> float:
    geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == body]
    return min((_geom_gap(model, data, g, point) for g in geoms), default=float("inf"))


def _geom_gap(model: Any, data: Any, g: int, point: np.ndarray) -> float:
    """Signed distance from ``point`` to geom ``g``'s surface (negative inside)."""
    import mujoco

    local = data.geom_xmat[g].reshape(3, 3).T @ (point - data.geom_xpos[g])
    size, kind = model.geom_size[g], model.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return float(np.linalg.norm(local) - size[0])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        on_axis = np.array([0.0, 0.0, np.clip(local[2], -size[1], size[1])])
        return float(np.linalg.norm(local - on_axis) - size[0])
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        radial, axial = np.hypot(local[0], local[1]) - size[0], abs(local[2]) - size[1]
        return float(max(radial, axial) if radial <= 0 or axial <= 0 else np.hypot(radial, axial))
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        excess = np.abs(local) - size
        return float(np.linalg.norm(np.maximum(excess, 0)) + min(excess.max(), 0.0))
    return float("inf")  # a plane, mesh or height field is no limb


def _box2d_gaps(joints: list[Any]) -> dict[str, tuple[float, float]]:
    """Box2D: each joint's local anchors on the polygons of its two bodies (child = body B)."""
    out = {}
    for k, joint in enumerate(joints):
        gap_b = _polygon_gap(joint.bodyB, joint.bodyB.GetLocalPoint(joint.anchorB))
        gap_a = _polygon_gap(joint.bodyA, joint.bodyA.GetLocalPoint(joint.anchorA))
        out[f"joint_{k}"] = (gap_b, gap_a)
    return out


def _polygon_gap(body: Any, point: Any) -> float:
    """How far ``point`` (body coordinates) lies outside the nearest convex polygon fixture of ``body``."""
    best = float("inf")
    for fixture in body.fixtures:
        vertices = np.asarray(fixture.shape.vertices, dtype=float)
        edges = np.roll(vertices, -1, axis=0) - vertices
        # Box2D keeps a polygon's vertices counter-clockwise, so (dy, -dx) points out of each edge
        normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.hypot(edges[:, 0], edges[:, 1])[:, None]
        best = min(best, float(np.max(np.sum((np.asarray(point) - vertices) * normals, axis=1))))
    return best
