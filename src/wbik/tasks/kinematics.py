"""The seeds' two basic kinematic maps and their Jacobians, from which most tasks are built.

phi_pos(q) = T_W->i v   (a point with offset v in link i's axes), world coordinates;
phi_vec(q) = R_W->i v   (a vector v attached to link i), world coordinates.
Column k of the Jacobians is a_k x (phi_pos - p_k) and a_k x phi_vec for a revolute joint k
on the path to i (axis a_k at p_k); Pinocchio's frame Jacobian in world-aligned axes gives
exactly that through [linear; angular] = [J_lin; J_ang].
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..configuration import WORLD_ALIGNED, Configuration


def point(conf: Configuration, frame_id: int, offset: np.ndarray):
    """phi_pos and its 3 x nv Jacobian J_lin - [R v]_x J_ang (world axes); also J_ang."""
    pose = conf.frame_pose(frame_id)
    lever = pose.rotation @ offset
    J = conf.frame_jacobian(frame_id, WORLD_ALIGNED)
    return pose.translation + lever, J[:3] - pin.skew(lever) @ J[3:], J[3:]


def vector(conf: Configuration, frame_id: int, v: np.ndarray):
    """phi_vec = R v and its 3 x nv Jacobian -[R v]_x J_ang (columns a_k x R v); also J_ang."""
    Rv = conf.frame_pose(frame_id).rotation @ v
    J_ang = conf.frame_jacobian(frame_id, WORLD_ALIGNED)[3:]
    return Rv, -pin.skew(Rv) @ J_ang, J_ang
