"""Contact modes, mode families and coparameters (paper sections III-B and IV-A).

A mode family assigns three stance feet to three bars and names the swing foot; its
coparameter chi in [0, 1]^3 places each stance foot along its bar (paper eq. 5).
A mode is a family together with a coparameter. Leg order is FL, FR, RL, RR.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rebar_planner.core.grid import RebarGrid

LEGS: tuple[str, ...] = ("FL", "FR", "RL", "RR")
FOOT_ON_BAR_GAP_M = 0.01  # a measured foot sphere this close to a bar's surface stands on it (estimate error)


@dataclass(frozen=True)
class ModeFamily:
    """Three stance feet on three bars, and the swing foot (a vertex of the mode graph)."""

    stance: tuple[tuple[str, int], ...]  # (leg, bar id) of each stance foot, in leg order
    swing_leg: str

    def __post_init__(self) -> None:
        legs = [leg for leg, _ in self.stance]
        if len(legs) != 3 or len(set(legs)) != 3 or self.swing_leg in legs or self.swing_leg not in LEGS:
            raise ValueError(f"inconsistent mode family: stance {self.stance}, swing {self.swing_leg}")
        if legs != sorted(legs, key=LEGS.index):
            raise ValueError(f"mode family stance must follow leg order {LEGS}: {legs}")

    @property
    def stance_legs(self) -> tuple[str, ...]:
        return tuple(leg for leg, _ in self.stance)

    def bar_of(self, leg: str) -> int:
        for stance_leg, bar_id in self.stance:
            if stance_leg == leg:
                return bar_id
        raise KeyError(f"leg {leg} is not in stance in {self}")


@dataclass(frozen=True)
class Mode:
    """A mode xi = <family, chi>: the family plus each stance foot's coparameter."""

    family: ModeFamily
    coparameters: tuple[float, ...]  # one per stance foot, same order as family.stance

    def __post_init__(self) -> None:
        if len(self.coparameters) != 3:
            raise ValueError(f"a mode needs three coparameters, got {self.coparameters}")
        for chi in self.coparameters:
            if not (0.0 <= chi <= 1.0):  # also rejects NaN
                raise ValueError(f"coparameter {chi} is outside [0, 1]")

    def coparameter_of(self, leg: str) -> float:
        return self.coparameters[self.family.stance_legs.index(leg)]

    def foothold_points(self, grid: RebarGrid) -> dict[str, np.ndarray]:
        """Bar-axis points (m) of the stance feet, by leg."""
        return {
            leg: grid.point_on_bar(bar_id, chi)
            for (leg, bar_id), chi in zip(self.family.stance, self.coparameters, strict=True)
        }


@dataclass(frozen=True)
class Foothold:
    """One foot resting on a bar at a coparameter."""

    leg: str
    bar_id: int
    coparameter: float


@dataclass(frozen=True)
class Lead:
    """A candidate contact sequence: the start footholds (all four feet) and the modes."""

    start_footholds: tuple[Foothold, ...]
    modes: tuple[Mode, ...]
    cost: float


def stance_footholds(footholds: tuple[Foothold, ...] | list[Foothold]) -> tuple[Foothold, ...]:
    """The four footholds of a stance in leg order; ValueError unless they name each leg once."""
    legs = [f.leg for f in footholds]
    if sorted(legs) != sorted(LEGS):
        raise ValueError(f"a stance needs one foothold for each of {', '.join(LEGS)}, got legs {legs}")
    return tuple(sorted(footholds, key=lambda f: LEGS.index(f.leg)))


def footholds_under_feet(grid: RebarGrid, feet_m: np.ndarray, foot_radius_m: float,
                         max_gap_m: float = FOOT_ON_BAR_GAP_M) -> tuple[Foothold, ...]:
    """Footholds of measured foot-sphere centres (4, 3), leg order: each on the bar under it, at its closest point.

    The bar is ``RebarGrid.bar_under``'s; a foot whose sphere is more than ``max_gap_m`` off that
    bar's surface stands on no bar (ValueError naming the leg and the gap): no snapping beyond it.
    """
    feet = np.asarray(feet_m, dtype=float)
    if feet.shape != (len(LEGS), 3) or not np.all(np.isfinite(feet)):
        raise ValueError(f"foot positions must be {len(LEGS)} finite points (x, y, z), got shape {feet.shape}")
    footholds = []
    for leg, centre in zip(LEGS, feet, strict=True):
        bar = grid.bar(grid.bar_under(centre, foot_radius_m))
        gap_m = abs(bar.distance_to(centre) - 0.5 * bar.diameter_m - foot_radius_m)
        if gap_m > max_gap_m:
            raise ValueError(f"foot {leg} at {np.round(centre, 4).tolist()} stands on no bar: the nearest, bar "
                             f"{bar.id}, is {gap_m * 1000.0:.1f} mm away (more than {max_gap_m * 1000.0:.1f} mm)")
        footholds.append(Foothold(leg, bar.id, bar.closest_coparameter(centre)))
    return tuple(footholds)
