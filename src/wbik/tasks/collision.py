"""CollisionTask: the seeds' soft collision penetration, a cost rather than a constraint."""

from __future__ import annotations

import numpy as np

from ..errors import WbikError, number, shorten
from .base import Task


class CollisionTask(Task):
    """phi(q) = 1/m sum_k [m - d_k]^+ over the scene's pairs (d_k signed distance, m margin).

    Zero when every pair is at least m apart; grows by 1 per metre of penetration of the
    margin. Jacobian -1/m sum_{d_k < m} dd_k/dq, with dd/dq = n . (J_b(p_b) - J_a(p_a)) from
    the witness points (``CollisionScene``). The margin cannot exceed the scene's influence
    distance: pairs farther apart are not computed.
    """

    dim = 1

    def __init__(self, scene, margin: float = 0.05, weight=1.0, gain: float = 1.0,
                 priority: int = 0, name: str = "collision"):
        limit = getattr(scene, "influence_distance", None)
        if limit is None:
            raise WbikError(f"a collision task needs a wbik CollisionScene, got {shorten(scene)}")
        self.scene = scene
        self.margin = number(margin, f"collision task margin (at most influence_distance = "
                             f"{limit:g} m)", low=0.0, low_open=True, high=limit)
        super().__init__(name, weight, gain, priority)

    @property
    def frame_ids(self) -> list[int]:
        return []

    def _target_from(self, conf) -> None:
        """The target is always zero penetration."""

    def compute(self, conf, e, J):
        D = self.scene.distances(conf)
        inside = D.d < self.margin
        e[0] = np.sum(self.margin - D.d[inside]) / self.margin
        if J is not None:
            J[0] = -np.sum(D.rows[inside], axis=0) / self.margin
