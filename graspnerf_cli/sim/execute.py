"""A simulated suction gripper that executes one grasp g = (x, d) in a ``PhysicsScene``.

The gripper is a cylindrical cup (a real pybullet collision body) whose tip is the suction point:

1. pre-grasp: the tip at x - 0.10 d (10 cm back along the approach);
2. guarded move along d: the cup advances by the exact clearance pybullet reports between it and every
   other body (sphere tracing, so it never tunnels or penetrates) and stops at first contact, or at
   x + 0.02 d (2 cm past x) with no contact;
3. suction: a fixed constraint between cup and object, only if the contact is on an object, the contact
   normal is within 20 degrees of -d and the cup's centre is over that object's face (a seal);
4. lift: 10 cm straight up (+z; along -d for the paper's d = (0, 0, -1)) in 0.5 s of simulated time, then hold for 1 s.

The grasp succeeds if the object rose at least 5 cm and is still held (on the cup, within 1 cm of where it
was attached) at the end of the hold. The cup is kinematic (moved pose by pose); objects are dynamic,
with mass and friction, so an object that is not held falls. No randomness: the same scene and grasp give
the same outcome.
"""

from __future__ import annotations

import numpy as np
import pybullet as p

from ..common.errors import UsageError
from .gripper import GraspOutcome, GripperConfig
from .physics import TIME_STEP, PhysicsScene


def check_direction(d) -> np.ndarray:
    """A unit approach vector, or a UsageError (zero or non-unit)."""
    d = np.asarray(d, dtype=np.float64).reshape(-1)
    if d.shape != (3,) or not np.all(np.isfinite(d)):
        raise UsageError(f"--direction must be three finite numbers, got {d.tolist()}")
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        raise UsageError("--direction is the zero vector", hint="give a unit approach vector, e.g. 0 0 -1")
    if abs(n - 1.0) > 1e-3:
        raise UsageError(f"--direction has length {n:.4g}, not 1", hint="give a unit approach vector, e.g. 0 0 -1")
    return d / n


def cup_orientation(d: np.ndarray) -> list[float]:
    """Quaternion (xyzw) turning the cup's +z axis (tip towards the hand) onto -d."""
    z = np.array([0.0, 0.0, 1.0])
    u = -np.asarray(d, dtype=np.float64)
    axis = np.cross(z, u)
    s, c = float(np.linalg.norm(axis)), float(np.dot(z, u))
    if s < 1e-12:
        return [0.0, 0.0, 0.0, 1.0] if c > 0 else [1.0, 0.0, 0.0, 0.0]
    angle = np.arctan2(s, c)
    return p.getQuaternionFromAxisAngle((axis / s).tolist(), float(angle))


class SuctionGripper:
    """The cup body in one ``PhysicsScene``; ``execute`` runs the whole protocol once."""

    def __init__(self, scene: PhysicsScene, cfg: GripperConfig | None = None):
        self.scene = scene
        self.cfg = cfg or GripperConfig()
        self.client = scene.client
        c, r, length = self.client, self.cfg.cup_radius, self.cfg.cup_length
        col = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=r, height=length, collisionFramePosition=[0, 0, length / 2], physicsClientId=c
        )
        # Mass 0: kinematic, moved pose by pose. Parked far above the table until used.
        self.body = p.createMultiBody(0, col, -1, basePosition=[0, 0, 5.0], physicsClientId=c)
        self.constraint: int | None = None

    def close(self) -> None:
        self.release()
        p.removeBody(self.body, physicsClientId=self.client)

    def release(self) -> None:
        if self.constraint is not None:
            p.removeConstraint(self.constraint, physicsClientId=self.client)
            self.constraint = None

    def _place(self, tip: np.ndarray, orn) -> None:
        p.resetBasePositionAndOrientation(self.body, tip.tolist(), orn, physicsClientId=self.client)

    def _nearest(self, reach: float):
        """(clearance, body, point on body, normal out of body) of the closest body within ``reach``."""
        best = None
        others = [self.scene.table, *(b.body for b in self.scene.bodies)]
        for other in others:
            for cp in p.getClosestPoints(self.body, other, reach, physicsClientId=self.client):
                if best is None or cp[8] < best[0]:
                    best = (cp[8], other, np.asarray(cp[6]), np.asarray(cp[7]))
        return best

    def _sealed(self, tip: np.ndarray, d: np.ndarray, body: int) -> bool:
        """The cup's centre line meets ``body`` within ``seal_depth`` of the tip (the cup is parked during
        the ray test, so the ray sees only the scene)."""
        # Cast through the object (a ray that ends inside a box can miss it), then check the distance.
        length = 1.0
        a = tip - self.cfg.seal_depth * d
        b = a + length * d
        pose = p.getBasePositionAndOrientation(self.body, physicsClientId=self.client)
        self._park()
        p.performCollisionDetection(physicsClientId=self.client)  # refresh the broadphase the ray uses
        hit = p.rayTest(a.tolist(), b.tolist(), physicsClientId=self.client)[0]
        self._place(np.asarray(pose[0]), pose[1])
        return hit[0] == body and hit[2] * length <= 2 * self.cfg.seal_depth

    def execute(self, x, d) -> GraspOutcome:
        cfg, scene = self.cfg, self.scene
        x = np.asarray(x, dtype=np.float64)
        d = check_direction(d)
        orn = cup_orientation(d)
        start = x - cfg.pregrasp * d
        total = cfg.pregrasp + cfg.overshoot
        # Guarded move: advance by the reported clearance (never less than min_step) until contact.
        s, contact = 0.0, None
        while True:
            tip = start + s * d
            self._place(tip, orn)
            near = self._nearest(reach=max(total - s, 0.0) + cfg.cup_length + cfg.cup_radius)
            if near is not None and near[0] <= cfg.contact_tolerance:
                contact = near
                break
            if s >= total:
                break
            gap = near[0] if near is not None else total
            s = min(total, s + max(gap - cfg.contact_tolerance / 2, cfg.min_step))
        if contact is None:
            self._park()
            return GraspOutcome(success=False, reason="no_contact", travel=s)
        _, body, point, normal = contact
        n = normal / max(np.linalg.norm(normal), 1e-12)
        angle = float(np.degrees(np.arccos(np.clip(np.dot(n, -d), -1.0, 1.0))))
        touched = scene.find(body)
        common = {
            "contact_point": point.tolist(),
            "contact_normal": n.tolist(),
            "normal_angle_deg": angle,
            "travel": s,
        }
        if touched is None:
            self._park()
            return GraspOutcome(success=False, reason="table_contact", **common)
        common |= {"object_slot": touched.slot, "object_name": touched.name}
        if angle > cfg.max_normal_angle_deg:
            self._park()
            return GraspOutcome(success=False, reason="side_contact", **common)
        if not self._sealed(tip, d, body):
            self._park()
            return GraspOutcome(success=False, reason="edge_contact", **common)
        # Suction: a fixed constraint holding the object where it is relative to the cup.
        c = self.client
        com_pos, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
        inv_pos, inv_orn = p.invertTransform(com_pos, com_orn)
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, tip.tolist(), orn)
        self.constraint = p.createConstraint(
            self.body, -1, body, -1, p.JOINT_FIXED, [0, 0, 0], [0, 0, 0], rel_pos,
            parentFrameOrientation=[0, 0, 0, 1], childFrameOrientation=rel_orn, physicsClientId=c,
        )  # fmt: skip
        p.changeConstraint(self.constraint, maxForce=cfg.suction_force, physicsClientId=c)
        z0 = scene.com_height(body)
        steps = max(1, int(round(cfg.lift_time / TIME_STEP)))
        up = np.array([0.0, 0.0, 1.0])
        for k in range(1, steps + 1):
            self._place(tip + (cfg.lift * k / steps) * up, orn)
            scene.step(TIME_STEP)
        scene.step(cfg.hold_time)
        rise = scene.com_height(body) - z0
        held = self._still_attached(body, rel_pos)
        ok = rise >= cfg.min_rise and held
        if not ok:
            self.release()
        return GraspOutcome(success=ok, reason=None if ok else "dropped", rise=rise, **common)

    def _still_attached(self, body: int, rel_pos) -> bool:
        """The object's centre of mass is within ``hold_tolerance`` of where the suction put it."""
        c = self.client
        cup_pos, cup_orn = p.getBasePositionAndOrientation(self.body, physicsClientId=c)
        com_pos, com_orn = p.getBasePositionAndOrientation(body, physicsClientId=c)
        # Where the cup tip sits in the object's frame now, against where it was attached.
        now, _ = p.multiplyTransforms(*p.invertTransform(com_pos, com_orn), cup_pos, cup_orn)
        return float(np.linalg.norm(np.subtract(now, rel_pos))) <= self.cfg.hold_tolerance

    def _park(self) -> None:
        self._place(np.array([0.0, 0.0, 5.0]), [0.0, 0.0, 0.0, 1.0])


def execute_grasp(scene: PhysicsScene, x, d=(0.0, 0.0, -1.0), cfg: GripperConfig | None = None) -> GraspOutcome:
    """Run the protocol once with a fresh gripper; the gripper is removed afterwards (a lifted object
    stays in the scene, resting wherever it falls once released: call ``PhysicsScene.remove`` to take it
    away, as clutter removal does)."""
    gripper = SuctionGripper(scene, cfg)
    try:
        return gripper.execute(x, d)
    finally:
        gripper.close()
