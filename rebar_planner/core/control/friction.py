"""Linearised friction cones shared by the MPC and the WBC.

A regular polygon inscribed in the cone ``|f_t| <= mu f_z`` with a vertex at 45 degrees: with
four sides it is the TO's pyramid (the square inscribed in the same cone), with eight it holds
that pyramid and more; neither asks for more tangential force than ``mu`` allows in any
direction. An axis-aligned pyramid
``|f_x|, |f_y| <= mu f_z`` reaches ``sqrt(2) mu`` at its corners: at 0.4 that is 0.57, all of
the sim's foot-bar friction (0.6), and a stance foot off a round bar's crest slid.
"""

from __future__ import annotations

import numpy as np


def friction_polygon(mu: float, sides: int = 8) -> np.ndarray:
    """(sides + 1, 3) rows ``A``: ``A[:sides] @ f <= 0`` keeps f in the polygon, ``A[sides] @ f`` is f_z (N)."""
    if not mu > 0.0:
        raise ValueError(f"friction coefficient must be positive, got {mu}")
    if sides < 3:
        raise ValueError(f"a friction polygon needs at least 3 sides, got {sides}")
    facet = 0.25 * np.pi + np.pi / sides + 2.0 * np.pi * np.arange(sides) / sides  # normals between the vertices
    rows = np.column_stack([np.cos(facet), np.sin(facet), np.full(sides, -mu * np.cos(np.pi / sides))])
    return np.vstack([rows, [0.0, 0.0, 1.0]])


def friction_bounds(sides: int, loaded: bool, min_normal_force_n: float, max_normal_force_n: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper bounds of one foot's ``friction_polygon`` rows; a foot in the air is unbounded."""
    if not loaded:
        return np.full(sides + 1, -np.inf), np.full(sides + 1, np.inf)
    return (np.append(np.full(sides, -np.inf), min_normal_force_n),
            np.append(np.zeros(sides), max_normal_force_n))


def friction_demand(forces: np.ndarray, min_normal_force_n: float = 1.0) -> float:
    """Largest tangential-to-normal ratio ``|f_t| / f_z`` of (..., 3) forces (N) pressing at least
    ``min_normal_force_n``: the friction coefficient the forces need."""
    forces = np.asarray(forces, dtype=float)
    fz = forces[..., 2]
    loaded = fz >= min_normal_force_n
    if not np.any(loaded):
        return 0.0
    return float((np.linalg.norm(forces[..., :2], axis=-1)[loaded] / fz[loaded]).max())
