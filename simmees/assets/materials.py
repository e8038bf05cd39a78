"""Materials of library objects: density (kg/m^3) and a friction scale.

``friction_scale`` multiplies the Coulomb coefficient a scene samples for the object (the paper
draws mu in [0, 1] per object); values < 1 make a material slippery, > 1 grippy.

=================  ==============  ==============  ======================================
material           density kg/m^3  friction_scale  typical use
=================  ==============  ==============  ======================================
plastic            1000            1.00            bottles, cups, toys, most primitives
wood               650             1.10            blocks, pegs, brackets
metal              2700            0.80            cans, brackets (aluminium)
steel_polished     7800            0.45            slippery metal parts (level 3)
rubber             1200            1.50            balls, stoppers
ceramic            2300            0.90            mugs, bowls, plates
cardboard          250             1.20            boxes
foam               60              1.30            light, soft-looking objects
glass              2500            0.50            bottles, jars (slippery)
ice_like           900             0.25            very slippery adversarial objects
=================  ==============  ==============  ======================================
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Material", "MATERIALS", "SLIPPERY", "get_material"]


@dataclass(frozen=True)
class Material:
    """A material: ``density`` in kg/m^3, ``friction_scale`` (dimensionless, multiplies mu)."""

    name: str
    density: float
    friction_scale: float
    description: str = ""


MATERIALS: dict[str, Material] = {
    m.name: m
    for m in (
        Material("plastic", 1000.0, 1.00, "bottles, cups, toys, most primitives"),
        Material("wood", 650.0, 1.10, "blocks, pegs, brackets"),
        Material("metal", 2700.0, 0.80, "cans, brackets (aluminium)"),
        Material("steel_polished", 7800.0, 0.45, "slippery metal parts"),
        Material("rubber", 1200.0, 1.50, "balls, stoppers"),
        Material("ceramic", 2300.0, 0.90, "mugs, bowls, plates"),
        Material("cardboard", 250.0, 1.20, "boxes"),
        Material("foam", 60.0, 1.30, "light objects"),
        Material("glass", 2500.0, 0.50, "bottles, jars (slippery)"),
        Material("ice_like", 900.0, 0.25, "very slippery adversarial objects"),
    )
}

#: materials with friction_scale <= 0.5, favoured by the level-3 (adversarial) families
SLIPPERY: tuple[str, ...] = tuple(n for n, m in MATERIALS.items() if m.friction_scale <= 0.5)


def get_material(name: str) -> Material:
    """The :class:`Material` called ``name``; ``KeyError`` listing the valid names otherwise."""
    try:
        return MATERIALS[name]
    except KeyError:
        raise KeyError(f"unknown material {name!r}; valid: {sorted(MATERIALS)}") from None
