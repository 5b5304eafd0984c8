"""Material laws, one per module, mixed by volume fraction: σ = Σ ν_i σ_i (eq. 2.47)."""

from __future__ import annotations

from ..errors import SceneError
from ..scene import MATERIAL_SPEC_COMMON, validate_table
from .anisotropic import ElasticAnisotropic, ElasticIsotropic, ElasticOrthotropic
from .base import MaterialLaw
from .elastic_fibre import ElasticFibre
from .elastoplastic_fibre import ElastoplasticFibre
from .mooney_rivlin import MooneyRivlin
from .viscous_cross import ViscousCross

LAWS: dict[str, type[MaterialLaw]] = {
    "elastic_fibre": ElasticFibre,
    "elastoplastic_fibre": ElastoplasticFibre,
    "elastic_isotropic": ElasticIsotropic,
    "elastic_orthotropic": ElasticOrthotropic,
    "elastic_anisotropic": ElasticAnisotropic,
    "mooney_rivlin": MooneyRivlin,
    "viscous_cross": ViscousCross,
}


def law_class(path: str, table: dict) -> type[MaterialLaw]:
    name = table.get("law")
    if name not in LAWS:
        raise SceneError(f"{path}.law", name, f"unknown law (known: {', '.join(LAWS)})")
    return LAWS[name]


def validate_fraction(path: str, table: dict, scene: dict) -> dict:
    """Keys of the fraction's law and their values (the law checks values where they enter)."""
    if not isinstance(table, dict):
        raise SceneError(path, table, "must be a table")
    cls = law_class(path, table)
    params = validate_table(path, table, {**MATERIAL_SPEC_COMMON, **cls.PARAMS})
    cls(path, params, scene)
    return params


def create_laws(scene: dict) -> list[tuple[float, MaterialLaw]]:
    """(ν_i, law_i) of every fraction; fibre families numbered 1, 2, ... in order.

    A fraction with ν_i = 0 adds no stiffness but keeps its output fields (a tracer yarn)."""
    laws, family = [], 0
    for i, params in enumerate(scene["material"]):
        law = LAWS[params["law"]](f"material[{i}]", params, scene)
        if law.kind == "fibre":
            family += 1
            law.family = family
        laws.append((params["volume_fraction"], law))
    return laws


def fibre_family_count(scene: dict) -> int:
    return sum(1 for params in scene["material"] if LAWS[params["law"]].kind == "fibre")
