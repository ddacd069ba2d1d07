"""The gimbal's shape from its MJCF: the bodies from the base down, their geoms, and the
bodies' poses for given joint angles, all in the gimbal base frame (x forward, y left,
z up; metres).

Read from the compiled model that :func:`quatgimbal.sim.model.load_model` configured, so
the payload rotation and the joint axes are the config's. The scene around the gimbal
(floor, targets) and the vehicle hinges above the base are left out. Quaternions are
x, y, z, w (MuJoCo's w, x, y, z are converted here, at the boundary).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import quaternion as quat
from ..sim.model import import_mujoco, load_model, xyzw_from_mujoco

# MuJoCo geom types (mjtGeom) by the name Rerun draws them with.
GEOM_KINDS = {2: "sphere", 3: "capsule", 4: "ellipsoid", 5: "cylinder", 6: "box", 7: "mesh"}


@dataclass(frozen=True)
class GeomShape:
    """One geom of a gimbal body: ``kind`` (sphere, capsule, ellipsoid, cylinder, box, mesh),
    MuJoCo's ``size`` (radius / half-lengths, m), its pose in the body (``pos`` m, ``quat``
    x, y, z, w), ``rgba`` (0..1) and, for meshes, ``vertices`` (m, geom frame) and ``faces``."""

    body: str
    name: str
    kind: str
    size: np.ndarray
    pos: np.ndarray
    quat: np.ndarray
    rgba: np.ndarray
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


class GimbalGeometry:
    """The bodies (``body_names``, base first, parents before children) and geoms
    (``geoms``) of a :class:`quatgimbal.sim.model.GimbalModel`, and :meth:`poses`."""

    def __init__(self, gimbal_model):
        mujoco = self._mj = import_mujoco()
        m = self._m = gimbal_model.model
        self._d = mujoco.MjData(m)
        self._qadr = [j.qpos_adr for j in gimbal_model.joints]
        self._base = gimbal_model.base_body
        self._body_ids = _subtree(m, self._base)
        self.body_names = tuple(_name(m.body(b).name, "body", b) for b in self._body_ids)
        names = dict(zip(self._body_ids, self.body_names))
        self.geoms = tuple(_geom(m, g, names[int(m.geom_bodyid[g])]) for g in range(m.ngeom)
                           if int(m.geom_bodyid[g]) in names and int(m.geom_type[g]) in GEOM_KINDS)

    def poses(self, angles) -> tuple[np.ndarray, np.ndarray]:
        """Body poses in the base frame for joint ``angles`` (rad, shape (N, n), config
        order): translations (N, bodies, 3) in m and quaternions (N, bodies, 4) x, y, z, w."""
        angles = np.atleast_2d(np.asarray(angles, dtype=np.float64))
        m, d, ids = self._m, self._d, self._body_ids
        xpos = np.empty((len(angles), len(ids), 3))
        xquat = np.empty((len(angles), len(ids), 4))
        base_pos = np.empty((len(angles), 1, 3))
        base_quat = np.empty((len(angles), 1, 4))
        for k, row in enumerate(angles):
            d.qpos[:] = 0.0
            d.qpos[self._qadr] = row
            self._mj.mj_kinematics(m, d)
            xpos[k], xquat[k] = d.xpos[ids], d.xquat[ids]
            base_pos[k, 0], base_quat[k, 0] = d.xpos[self._base], d.xquat[self._base]
        inv = quat.conjugate(xyzw_from_mujoco(base_quat))
        inv = np.broadcast_to(inv, xquat.shape)
        return quat.rotate(inv, xpos - base_pos), quat.multiply(inv, xyzw_from_mujoco(xquat))

def _subtree(m, root: int) -> list[int]:
    """Body ids of ``root`` and its descendants, parents before children."""
    ids = [root]
    for b in range(root + 1, m.nbody):
        if int(m.body_parentid[b]) in ids:
            ids.append(b)
    return ids


def _name(name: str, what: str, index: int) -> str:
    return name if name else f"{what}_{index}"


def _geom(m, g: int, body: str) -> GeomShape:
    kind = GEOM_KINDS[int(m.geom_type[g])]
    rgba = np.array(m.geom_rgba[g], dtype=np.float64)
    mat = int(m.geom_matid[g])
    if mat >= 0:
        rgba = np.array(m.mat_rgba[mat], dtype=np.float64)
    vertices = faces = None
    if kind == "mesh":
        mesh = int(m.geom_dataid[g])
        v0, nv = int(m.mesh_vertadr[mesh]), int(m.mesh_vertnum[mesh])
        f0, nf = int(m.mesh_faceadr[mesh]), int(m.mesh_facenum[mesh])
        vertices = np.array(m.mesh_vert[v0:v0 + nv], dtype=np.float64)
        faces = np.array(m.mesh_face[f0:f0 + nf], dtype=np.uint32)
    return GeomShape(body=body, name=_name(m.geom(g).name, "geom", g), kind=kind,
                     size=np.array(m.geom_size[g], dtype=np.float64),
                     pos=np.array(m.geom_pos[g], dtype=np.float64),
                     quat=xyzw_from_mujoco(m.geom_quat[g]), rgba=rgba, vertices=vertices, faces=faces)


def geometry_for(cfg) -> GimbalGeometry | None:
    """The geometry of a config's gimbal: its MuJoCo model (sim configs) or its twin's
    (Dynamixel configs with ``backend.twin_model``); None for a Dynamixel config without one."""
    if cfg.backend.kind == "dynamixel":
        if cfg.backend.twin_model is None:
            return None
        from ..emulator.twin import twin_sim_config

        cfg = twin_sim_config(cfg)
    return GimbalGeometry(load_model(cfg))
