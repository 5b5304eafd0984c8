"""The JIT's work shared and not repeated (fibre_dolfinx.core._compat): the same integrand is
one kernel whatever was built before it, a problem's cold kernels are compiled on every rank
at once, and the outputs that made runs slow (summary JSON, probes.png) keep their content."""

import json
import math
from pathlib import Path

import numpy as np
import ufl
from dolfinx import fem, mesh
from mpi4py import MPI
from util import COMM

from fibre_dolfinx.core import _compat
from fibre_dolfinx.outputs.plots import probe_panels
from fibre_dolfinx.outputs.records import _json_default, finite, strict_json


def _square():
    return mesh.create_unit_square(COMM, 2, 2)


def _form(msh, constants: int):
    """Σ c_k·u·v over `constants` Constants, built after 0 or 95 other Constants."""
    V = fem.FunctionSpace(msh, ("Lagrange", 1))
    u, v = ufl.TrialFunction(V), ufl.TestFunction(V)
    cs = [fem.Constant(msh, float(k + 1)) for k in range(constants)]
    product = cs[0]
    for c in cs[1:]:
        product = product * c
    return product * u * v * ufl.dx


def _signature_after_a_digit(msh, constants: int = 3) -> tuple[str, str]:
    """The form's signature built within one decade of Constant counts, and built again with
    its Constants' counts across a power of ten (…99, 1…00, 1…01: a digit more)."""
    while True:                             # the first form's counts within one decade
        start = fem.Constant(msh, 0.0).count() + 1          # its first Constant's
        if len(str(start)) == len(str(start + constants - 1)):
            break
    within = _form(msh, constants).signature()
    count = fem.Constant(msh, 0.0).count()
    power = 10 ** len(str(count + constants + 1))
    for _ in range(power - 2 - count - 1):
        fem.Constant(msh, 0.0)
    assert fem.Constant(msh, 0.0).count() + 1 == power - 1     # the next three: across
    return within, _form(msh, constants).signature()


def test_the_same_integrand_is_one_kernel_whatever_came_before():
    """UFL sorts a product's Constant factors when it is built; by repr (the count as a
    string) Constant 100 came before Constant 99, so the same form built after another number
    of Constants had another signature (a second compile). With UFL's own order the two
    signatures differ (so this test sees the defect); with _compat's they are equal."""
    import ufl.sorting
    msh = _square()
    table = ufl.sorting._terminal_cmps
    ours = table[ufl.Constant._ufl_typecode_]
    try:
        table[ufl.Constant._ufl_typecode_] = ufl.sorting._cmp_terminal_by_repr
        within, across = _signature_after_a_digit(msh)
        assert within != across
    finally:
        table[ufl.Constant._ufl_typecode_] = ours
    within, across = _signature_after_a_digit(msh)
    assert within == across


def test_cold_kernels_are_compiled_on_every_rank_at_once(tmp_path_factory):
    """Four distinct cold forms in an empty cache of their own: the ranks' shares disjoint,
    every one a module that dolfinx's look-up then uses (rank 0's name: nothing compiled for
    nothing), every rank with a share where the ranks sign the forms alike, and afterwards
    nothing left to compile."""
    import ffcx
    from dolfinx import jit

    cache = COMM.bcast(str(tmp_path_factory.mktemp("jit")) if COMM.rank == 0 else None)
    options = {"cache_dir": cache}
    msh = _square()
    forms = [_form(msh, k) for k in (1, 2, 3, 4)]
    p_ffcx, p_jit = ffcx.get_parameters({"scalar_type": "double"}), jit.get_parameters(options)
    names = COMM.bcast([_compat._module_name(f, p_ffcx, p_jit) for f in forms])   # rank 0's
    own = [_compat._module_name(f, p_ffcx, p_jit) for f in forms]
    alike = COMM.allreduce(int(own == names), op=MPI.MIN)
    shares = COMM.allgather(_compat.compile_ahead(COMM, forms, options))
    compiled = [k for share in shares for k in share]
    assert len(compiled) == len(set(compiled))
    if COMM.size == 1:
        assert compiled == []                           # one rank: dolfinx's own path
    elif alike:
        assert sorted(compiled) == [0, 1, 2, 3] and all(shares)
    COMM.barrier()
    ahead = {p.name[: -len(".c.cached")] for p in Path(cache).glob("libffcx_forms_*.c.cached")}
    assert ahead <= set(names)                          # none compiled for nothing
    for f in forms:
        _compat.form(f, options)
    COMM.barrier()
    after = {p.name[: -len(".c.cached")] for p in Path(cache).glob("libffcx_forms_*.c.cached")}
    assert set(names) <= after
    # nothing left to compile: a second call finds every form in the cache
    assert COMM.allgather(_compat.compile_ahead(COMM, forms, options)) == [[]] * COMM.size


def test_strict_json_is_the_same_document():
    """The summary writer (C encoder, two levels laid out) parses to what json's indented
    writer gave, non-finite numbers as null, numpy values as numbers, keys that are not
    strings as json spells them; strict (no NaN)."""
    data = {"status": "completed", "steps": [
        {"load_factor": 0.5, "iterations": [{"eps_u": math.inf}, {"eps_u": 1e-12}],
         "probes": {"f": np.float64(2.5), "n": np.int64(3), "profile": np.arange(3.0)}},
        {"load_factor": 1.0, "iterations": [], "probes": {"f": math.nan}}],
        "timing": {"total_s": 1.25}, "empty": {}, "text": "Infinity",
        "keys": {1: "int", 2.5: "float", None: "none", False: "bool", 'a"q': "quoted"}}
    text = strict_json(data)
    old = json.dumps(finite(data), indent=1, default=_json_default, allow_nan=False)
    assert json.loads(text) == json.loads(old)
    assert json.loads(text)["steps"][1]["probes"]["f"] is None
    assert "NaN" not in text and "Infinity" in text      # only inside the string
    steps = [line for line in text.splitlines() if line.lstrip().startswith('{"load_factor"')]
    assert len(steps) == 2                              # one line per step


def test_probe_panels_group_the_plies():
    names = ["mould_z_N", "s2_min_ply1", "s2_min_ply2", "contour_ply1_radius_mm",
             "contour_ply2_radius_mm", "shear_min_ply1"]
    panels = probe_panels(names)
    assert list(panels) == ["mould_z_N", "s2_min", "contour_radius_mm", "shear_min"]
    assert panels["contour_radius_mm"] == [("contour_ply1_radius_mm", "ply 1"),
                                           ("contour_ply2_radius_mm", "ply 2")]
    assert panels["mould_z_N"] == [("mould_z_N", "")]
