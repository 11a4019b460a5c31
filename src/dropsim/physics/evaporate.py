"""Evaporation of surface droplets, diffusion-limited: dm/dt = -k a (k = ``evaporation``,
kg/(m s); a the contact radius). A droplet that would fall below ``min_mass`` evaporates away
and its slot is freed; every kilogram is counted in ``pool.evaporated`` of the slot (kept when
the slot is freed, so the mass budget is exact)."""

from __future__ import annotations

from ..backend import warp
from .model import StepParams
from .pool import FREE, Pool

wp = warp()

__all__ = ["evaporated_mass", "evaporate"]


def evaporated_mass(k, a, dt):
    """Mass (kg) a droplet of contact radius ``a`` loses in ``dt`` (host twin of the kernel's law)."""
    return k * a * dt


@wp.func
def evaporate(i: int, a: float, sp: StepParams, pool: Pool) -> int:
    """One step of evaporation of droplet i of contact radius a; 0 if it is gone."""
    m = pool.mass[i]
    dm = wp.float64(sp.evaporation * a * sp.dt)
    if m - dm < wp.float64(sp.min_mass):
        pool.evaporated[i] = pool.evaporated[i] + m
        pool.mass[i] = wp.float64(0.0)
        pool.phase[i] = FREE
        pool.id[i] = -1
        slot = wp.atomic_add(pool.free_top, 0, 1)
        pool.free_stack[slot] = i
        return 0
    pool.evaporated[i] = pool.evaporated[i] + dm
    pool.mass[i] = m - dm
    return 1
