"""Evaporation of surface droplets, diffusion-limited: dm/dt = -k a (k = ``evaporation``,
kg/(m s); a the contact radius). A droplet that would fall below ``min_mass`` evaporates away
and its slot is freed; every kilogram is counted in ``pool.evaporated`` of the slot (kept when
the slot is freed, so the mass budget is exact).

Trail droplets lighter than ``film_mass`` that are older than ``film_age`` join the wetness film
(:func:`join_film`): their mass is counted in ``pool.stats[ST_FILM]`` and their slot is freed,
so a scene that sheds trails for minutes does not fill its pool with specks too small to move
(the wetness map keeps showing where they were)."""

from __future__ import annotations

from ..backend import warp
from .model import StepParams
from .pool import ST_FILM, TRAIL, Pool, free_slot

wp = warp()

__all__ = ["evaporated_mass", "evaporate", "join_film", "joins_film"]


def joins_film(is_trail, mass, age, film_mass, film_age):
    """Host twin of :func:`join_film`'s test: a trail droplet lighter than ``film_mass`` (kg)
    older than ``film_age`` (s) leaves the pool for the wetness film."""
    return is_trail & (mass < film_mass) & (age > film_age)


def evaporated_mass(k, a, dt):
    """Mass (kg) a droplet of contact radius ``a`` loses in ``dt`` (host twin of the kernel's law)."""
    return k * a * dt


@wp.func
def evaporate(i: int, a: float, k: float, sp: StepParams, pool: Pool) -> int:
    """One step of evaporation at rate k (kg/(m s)) of droplet i of contact radius a; 0 if it
    is gone."""
    m = pool.mass[i]
    dm = wp.float64(k * a * sp.dt)
    if m - dm < wp.float64(sp.min_mass):
        pool.evaporated[i] = pool.evaporated[i] + m
        free_slot(pool, i)
        return 0
    pool.evaporated[i] = pool.evaporated[i] + dm
    pool.mass[i] = m - dm
    return 1


@wp.func
def join_film(i: int, sp: StepParams, pool: Pool) -> int:
    """Droplet i joins the wetness film when it is a small, old trail droplet; 1 if it did."""
    if sp.film_mass <= 0.0 or (pool.flags[i] & TRAIL) == 0:
        return 0
    m = pool.mass[i]
    if m >= wp.float64(sp.film_mass) or float(pool.age[i]) <= sp.film_age:
        return 0
    wp.atomic_add(pool.stats, ST_FILM, m)
    free_slot(pool, i)
    return 1
