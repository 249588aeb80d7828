"""Every conversion between the Pinocchio and MuJoCo state conventions lives here.

Pinocchio (the rig, :mod:`animtool.rig`): ``q = [p (3), quat xyzw (4), hinge angles]``,
``v = [v_lin (3), omega (3), hinge rates]`` with the free flyer's linear and angular
velocity both in the root's LOCAL frame (``v_lin`` is the root origin's velocity seen in
the root frame).

MuJoCo (the MJCF of :mod:`animtool.falling.mjcf`): ``qpos = [p (3), quat wxyz (4), hinges]``,
``qvel = [v_lin (3), omega (3), hinge rates]`` with the free joint's linear velocity in the
WORLD frame and its angular velocity in the body's local frame.

So ``qvel = A(q) v`` with ``A = blockdiag(R, I_3, I_n)`` (``R`` the root's rotation) after
the hinges are put in MuJoCo's order (looked up by joint name; the MJCF nests the bodies
in the rig's order, so it is the identity for a rig built by :func:`animtool.rig.load_rig`).
Kinetic energy is the same in both, hence ``M_pin = A^T M_mj A``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..rig import Rig
from .mjcf import ROOT_JOINT, joint_names


@dataclass(frozen=True)
class StateMap:
    """Index maps between one rig's Pinocchio vectors and its MuJoCo model's.

    ``pin_q`` / ``mj_q``: matching hinge indices in ``q`` and ``qpos``; ``pin_v`` / ``mj_v``
    the same in ``v`` and ``qvel``; ``root_q`` / ``root_v`` the free joint's addresses."""

    nq: int
    nv: int
    pin_q: np.ndarray
    mj_q: np.ndarray
    pin_v: np.ndarray
    mj_v: np.ndarray
    root_q: int
    root_v: int

    @staticmethod
    def build(rig: Rig, model) -> "StateMap":
        import mujoco

        if model.nq != rig.nq or model.nv != rig.nv:
            raise ValueError(f"MuJoCo model has nq={model.nq}, nv={model.nv}; the rig {rig.nq}, {rig.nv}")
        pin_q, mj_q, pin_v, mj_v = [], [], [], []
        for seg in rig.joints:
            for i, name in enumerate(joint_names(seg)):
                j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
                if j < 0:
                    raise ValueError(f"MuJoCo model has no joint {name!r}")
                pin_q.append(seg.idx_q + i)
                mj_q.append(int(model.jnt_qposadr[j]))
                pin_v.append(seg.idx_v + i)
                mj_v.append(int(model.jnt_dofadr[j]))
        r = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, ROOT_JOINT)
        return StateMap(nq=rig.nq, nv=rig.nv, pin_q=np.array(pin_q), mj_q=np.array(mj_q), pin_v=np.array(pin_v),
                        mj_v=np.array(mj_v), root_q=int(model.jnt_qposadr[r]), root_v=int(model.jnt_dofadr[r]))

    # ----- configurations ------------------------------------------------------------
    def qpos(self, q: np.ndarray) -> np.ndarray:
        """Pinocchio ``q`` -> MuJoCo ``qpos`` (quaternion xyzw -> wxyz)."""
        q = np.asarray(q, dtype=float)
        out = np.zeros(self.nq)
        r = self.root_q
        out[r:r + 3] = q[0:3]
        out[r + 3] = q[6]
        out[r + 4:r + 7] = q[3:6]
        out[self.mj_q] = q[self.pin_q]
        return out

    def q(self, qpos: np.ndarray) -> np.ndarray:
        """MuJoCo ``qpos`` -> Pinocchio ``q`` (quaternion wxyz -> xyzw)."""
        qpos = np.asarray(qpos, dtype=float)
        out = np.zeros(self.nq)
        r = self.root_q
        out[0:3] = qpos[r:r + 3]
        out[3:6] = qpos[r + 4:r + 7]
        out[6] = qpos[r + 3]
        out[self.pin_q] = qpos[self.mj_q]
        return out

    # ----- velocities ------------------------------------------------------------------
    @staticmethod
    def root_rotation(q: np.ndarray) -> np.ndarray:
        """The root's rotation matrix (world <- root) from a Pinocchio ``q``."""
        x, y, z, w = np.asarray(q[3:7], dtype=float) / np.linalg.norm(q[3:7])
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                         [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                         [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])

    def qvel(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Pinocchio ``v`` at ``q`` -> MuJoCo ``qvel`` (root linear velocity local -> world)."""
        v = np.asarray(v, dtype=float)
        out = np.zeros(self.nv)
        r = self.root_v
        out[r:r + 3] = self.root_rotation(q) @ v[0:3]
        out[r + 3:r + 6] = v[3:6]
        out[self.mj_v] = v[self.pin_v]
        return out

    def v(self, q: np.ndarray, qvel: np.ndarray) -> np.ndarray:
        """MuJoCo ``qvel`` -> Pinocchio ``v`` at ``q`` (a Pinocchio configuration)."""
        qvel = np.asarray(qvel, dtype=float)
        out = np.zeros(self.nv)
        r = self.root_v
        out[0:3] = self.root_rotation(q).T @ qvel[r:r + 3]
        out[3:6] = qvel[r + 3:r + 6]
        out[self.pin_v] = qvel[self.mj_v]
        return out

    def to_mujoco(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) Pinocchio -> (qpos, qvel) MuJoCo."""
        return self.qpos(q), self.qvel(q, v)

    def to_pinocchio(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(qpos, qvel) MuJoCo -> (q, v) Pinocchio."""
        q = self.q(qpos)
        return q, self.v(q, qvel)

    def velocity_matrix(self, q: np.ndarray) -> np.ndarray:
        """``A(q)`` with ``qvel = A v`` (nv x nv)."""
        A = np.zeros((self.nv, self.nv))
        r = self.root_v
        A[r:r + 3, 0:3] = self.root_rotation(q)
        A[r + 3:r + 6, 3:6] = np.eye(3)
        A[self.mj_v, self.pin_v] = 1.0
        return A

    def mass_matrix_to_pinocchio(self, q: np.ndarray, M_mj: np.ndarray) -> np.ndarray:
        """MuJoCo's joint-space mass matrix (``mj_fullM``) in Pinocchio's coordinates: ``A^T M A``."""
        A = self.velocity_matrix(q)
        return A.T @ M_mj @ A
