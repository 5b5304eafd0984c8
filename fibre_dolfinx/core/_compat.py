"""Everything that differs between dolfinx releases lives here (written for Debian 12's 0.5.2).

Leaving 0.5.2 means editing this module only; the rest of fibre_dolfinx imports these names.
The traps of 0.5.2 these wrappers avoid are in docs/dolfinx-0.5.2.md.
"""

from __future__ import annotations

import dolfinx.fem.petsc  # noqa: F401  (binds fem.petsc explicitly, required from 0.7 on)
import numpy as np
import ufl
from dolfinx import cpp as _cpp
from dolfinx import fem, geometry, io, jit, la
from dolfinx import mesh as dmesh
from dolfinx.io import gmshio  # noqa: F401  (0.5.2: `import dolfinx.io` does not bind gmshio)
from mpi4py import MPI
from petsc4py import PETSc

from .gmsh_sigint import keep_sigint_from_gmsh

ScalarType = PETSc.ScalarType
DOLFINX_VERSION = "0.5.2"
_FORM_COMPILER_OPTIONS = {"scalar_type": "double"}

# -- function spaces ---------------------------------------------------------------------------


def vector_space(msh: dmesh.Mesh, family: str, degree: int, dim: int) -> fem.FunctionSpace:
    """Vector Lagrange space with `dim` components (0.7+: fem.functionspace(msh, (f, k, (d,))))."""
    return fem.VectorFunctionSpace(msh, (family, degree), dim=dim)


def scalar_space(msh: dmesh.Mesh, family: str, degree: int) -> fem.FunctionSpace:
    return fem.FunctionSpace(msh, (family, degree))


def tensor_space(msh: dmesh.Mesh, family: str, degree: int, shape: tuple) -> fem.FunctionSpace:
    """Tensor-valued Lagrange space (0.7+: fem.functionspace(msh, (f, k, shape)))."""
    return fem.TensorFunctionSpace(msh, (family, degree), shape=shape)


def space_like(V: fem.FunctionSpace) -> fem.FunctionSpace:
    """A space of V's element and dofmap that is a space of its own: its own block in Newton's
    vector, Dirichlet conditions of its own (0.5.2's C++ FunctionSpace::contains compares the
    spaces' root ids, new with every C++ FunctionSpace), without a JIT lookup and a dofmap of
    its own (create_dofmap: most of a space's cost; 0.5.2: fem.FunctionSpace from a C++
    FunctionSpace(mesh, element, dofmap), as fem.FunctionSpace makes it)."""
    cpp = _cpp.fem.FunctionSpace(V._cpp_object.mesh, V._cpp_object.element,
                                 V._cpp_object.dofmap)
    space = fem.FunctionSpace(V.mesh, V.ufl_element(), cpp)
    space._like = V                 # (keeps V's compiled element alive with the copy)
    return space


def quadrature_space(msh: dmesh.Mesh, degree: int, shape: tuple = ()) -> fem.FunctionSpace:
    """Quadrature space of the default scheme (0.7+: basix.ufl.quadrature_element)."""
    cell = msh.ufl_cell()
    if shape == ():
        element = ufl.FiniteElement("Quadrature", cell, degree, quad_scheme="default")
    elif len(shape) == 1:
        element = ufl.VectorElement("Quadrature", cell, degree, dim=shape[0],
                                    quad_scheme="default")
    else:
        element = ufl.TensorElement("Quadrature", cell, degree, shape=shape,
                                    quad_scheme="default")
    return fem.FunctionSpace(msh, element)


def dofmap_array(V: fem.FunctionSpace) -> np.ndarray:
    """Cell → dof table as a 2D array (0.5.2: AdjacencyList; 0.7+: already an array)."""
    ncells = V.mesh.topology.index_map(V.mesh.topology.dim)
    n = ncells.size_local + ncells.num_ghosts
    return V.dofmap.list.array.reshape(n, V.dofmap.dof_layout.num_dofs)


def geometry_dofmap(msh: dmesh.Mesh) -> np.ndarray:
    tdim = msh.topology.dim
    n = msh.topology.index_map(tdim).size_local + msh.topology.index_map(tdim).num_ghosts
    return msh.geometry.dofmap.array.reshape(n, msh.geometry.cmap.create_dof_layout().num_dofs)


def boundary_segments(msh: dmesh.Mesh) -> np.ndarray:
    """(n, 2, 3) end points of this rank's owned exterior facets of a mesh of straight
    triangles: each facet's cell's other two nodes (facet i of a triangle is opposite its
    vertex i, and P1 geometry nodes are in vertex order; cpp.mesh.entities_to_geometry does it
    in general but takes the C++ mesh, which Debian's 0.5.2 wraps as `_mesh`)."""
    tdim = msh.topology.dim
    msh.topology.create_connectivity(tdim - 1, tdim)
    msh.topology.create_connectivity(tdim, tdim - 1)
    facets = dmesh.exterior_facet_indices(msh.topology)
    facets = facets[facets < msh.topology.index_map(tdim - 1).size_local]
    f2c, c2f = msh.topology.connectivity(tdim - 1, tdim), msh.topology.connectivity(tdim,
                                                                                    tdim - 1)
    nodes = geometry_dofmap(msh)
    segments = np.zeros((len(facets), 2, 3))
    for row, facet in enumerate(facets):
        cell = f2c.links(facet)[0]
        local = int(np.flatnonzero(c2f.links(cell) == facet)[0])
        segments[row] = msh.geometry.x[np.delete(nodes[cell], local)]
    return segments


def ufl_domain(expr):
    """The mesh (ufl domain) of an expression (newer UFL: ufl.domain.extract_unique_domain)."""
    return expr.ufl_domain()


# -- forms and JIT ---------------------------------------------------------------------------


def _compare_constants(a: ufl.Constant, b: ufl.Constant) -> int:
    return (a.count() > b.count()) - (a.count() < b.count())


def order_constants_by_creation() -> None:
    """UFL 2022.2 sorts the operands of a sum or product of Constants by their repr, in which
    the Constant's global count is a string: Constant 10 sorts before Constant 9. The same
    integrand built after another number of Constants (another test, another scene before it
    in the process) got its factors in another order, so another FFCx signature and a second
    compile of the same kernel (the bending Jacobian twice: 62 s of gcc, measured in one cold
    suite). Sorting Constants by their count as a number (as UFL does Coefficients) keeps the
    order of creation, which one code path repeats. Idempotent; 2023.2+: check upstream."""
    import ufl.sorting
    ufl.sorting._terminal_cmps[ufl.Constant._ufl_typecode_] = _compare_constants


order_constants_by_creation()


def load_cached_kernels_by_path() -> None:
    """FFCx 0.5's look-up of a compiled kernel (codegeneration/jit.get_cached_module) makes a
    FileFinder of the cache directory and invalidates its caches at every hit, so each hit
    lists the whole directory (four files a kernel): 2 ms a hit in a cache of some 720
    kernels, 5368 hits and 10.5 s of rank 0's 555 s in a profiled warm suite, and more in a
    user's cache that has grown over months. A kernel the cache holds (its .c.cached marker
    written after the module) is loaded here from its file, by the extension loader that
    FileFinder would choose; anything else (a miss, a compile another process has not
    finished) goes to FFCx's own function as before. Idempotent (0.6+: check upstream)."""
    import importlib.machinery
    import importlib.util
    from pathlib import Path

    import ffcx.codegeneration.jit as ffcx_jit
    original = ffcx_jit.get_cached_module
    if getattr(original, "_by_path", False):
        return

    def get_cached_module(module_name, object_names, cache_dir, timeout):
        cache_dir = Path(cache_dir)
        if (cache_dir / f"{module_name}.c.cached").exists():
            for suffix in importlib.machinery.EXTENSION_SUFFIXES:
                path = cache_dir / f"{module_name}{suffix}"
                if path.exists():
                    spec = importlib.util.spec_from_file_location(module_name, path)
                    module = importlib.util.module_from_spec(spec)
                    spec.loader.exec_module(module)
                    return [getattr(module.lib, name) for name in object_names], module
        return original(module_name, object_names, cache_dir, timeout)

    get_cached_module._by_path = True
    ffcx_jit.get_cached_module = get_cached_module


load_cached_kernels_by_path()


def _module_name(expr, p_ffcx: dict, p_jit: dict) -> str:
    """The cache module FFCx 0.5 compiles a form, or an (expression, points) pair, into
    (ffcx.codegeneration.jit.compile_forms, compile_expressions)."""
    import ffcx.codegeneration.jit as ffcx_jit
    import ffcx.naming
    options = (ffcx_jit._compute_parameter_signature(p_ffcx)
               + str(p_jit["cffi_extra_compile_args"]) + str(p_jit["cffi_debug"]))
    prefix = "libffcx_expressions_" if isinstance(expr, tuple) else "libffcx_forms_"
    return prefix + ffcx.naming.compute_signature([expr], options)


def _compile_cost(expr) -> int:
    """A form's compile time in units of a linear cell kernel's, for compile_ahead's shares:
    a bilinear kernel costs a few linear ones (4), an interior facet's element tensor has
    twice the dofs along each argument (both cells': 2 per argument). Measured on the C0-IP
    bending Jacobian's forms: the interior edges' 29.6 s, the cells' 7.6 s, the clamped edges'
    5.4 s, the membrane's 2.9 s, its residuals' 0.4–1.5 s; by arity alone the two largest
    went to one rank (38 s against 10 s). An (expression, points) pair: 1."""
    if isinstance(expr, tuple):
        return 1
    arity = len(expr.arguments())
    interior = any(i.integral_type() == "interior_facet" for i in expr.integrals())
    return (4 if arity == 2 else 1) * (2 if interior else 1) ** arity


def compile_ahead(comm, forms: list, jit_options: dict | None = None) -> list[int]:
    """Compile the kernels of `forms` (UFL forms, or (expression, points) pairs as
    fem.Expression takes them) not yet in the JIT cache, spread over the ranks.

    dolfinx 0.5.2 compiles every form on rank 0 while the other ranks wait (jit.mpi_jit); a
    problem's residual and Jacobian parts are compiled one after the other, so on 2 ranks one
    core idles through a cold set-up. Here rank 0 lists the misses and every rank compiles its
    share with the local JIT (the longest first, to the least loaded rank, by
    _compile_cost); what follows (fem.form, _Compiled, fem.Expression) finds them in the
    cache. A failure on any rank (a compile error, a set-up stop: both Exceptions) is raised
    on every rank, as dolfinx's JIT does. Returns the indices of the forms this rank compiled."""
    if comm.size == 1 or len(forms) < 2:
        return []
    import ffcx
    p_ffcx = ffcx.get_parameters(_FORM_COMPILER_OPTIONS)
    p_jit = jit.get_parameters(jit_options or {})
    missing: dict[int, str] | None = None
    if comm.rank == 0:
        names: dict[str, int] = {}
        for k, expr in enumerate(forms):
            name = _module_name(expr, p_ffcx, p_jit)
            if name not in names and not (p_jit["cache_dir"] / f"{name}.c.cached").exists():
                names[name] = k
        missing = {k: name for name, k in names.items()}
    missing = comm.bcast(missing, root=0)
    if len(missing) < 2:
        return []                           # nothing to share: the usual path compiles it
    load = [0] * comm.size
    mine = []
    for k in sorted(missing, key=lambda k: -_compile_cost(forms[k])):
        rank = load.index(min(load))
        load[rank] += _compile_cost(forms[k])
        # only a form whose signature is rank 0's here too: rank 0 compiles (and dolfinx
        # looks up) under rank 0's name, so a module of another name would be compiled for
        # nothing (measured: a product of four Constants signed differently on rank 1)
        if rank == comm.rank and (rank == 0 or
                                  _module_name(forms[k], p_ffcx, p_jit) == missing[k]):
            mine.append(k)
    error: Exception | None = None
    try:
        for k in mine:
            jit.ffcx_jit.__wrapped__(forms[k], form_compiler_params=_FORM_COMPILER_OPTIONS,
                                     jit_params=jit_options or {})
    except Exception as e:                 # noqa: BLE001  (raised below, on every rank)
        error = e
    if comm.allreduce(error is not None, op=MPI.LOR):
        raise error or RuntimeError("Failed just-in-time compilation of a form on another "
                                    "rank")
    return mine


def form(expr, jit_options: dict | None = None):
    """Compile a UFL form (0.6+: jit_options=, form_compiler_options=)."""
    return fem.form(expr, jit_params=jit_options or {})


def _rule_key(metadata: dict) -> tuple:
    """A hashable key of measure metadata (custom rules carry tuples of points and weights)."""
    return tuple(sorted(metadata.items()))


def split_by_quadrature(expr: ufl.Form) -> list[ufl.Form]:
    """The integrals of a form grouped into one form per quadrature rule (measure metadata).

    FFCx 0.5 generates ONE kernel for all dx integrals of a form and keeps the values it computes
    outside the quadrature loops in a scope shared by all rules. A one-point rule makes every
    value loop-independent, so another rule of the same kernel silently reuses e.g. grad u at the
    centroid (selective reduced integration: residual and Jacobian both wrong, found by a finite-
    difference check). Compiling one form per rule gives each rule its own kernel.

    The parts are kept in the form's `_cache` (UFL's dict for frameworks): the same objects
    each time, so that their signatures (UFL caches one per Form object) are computed once,
    by compile_ahead or by the JIT's look-up, not by both."""
    cache = expr._cache
    if "fibre_dolfinx_rules" not in cache:
        groups: dict[tuple, list] = {}
        for integral in expr.integrals():
            groups.setdefault(_rule_key(integral.metadata()), []).append(integral)
        cache["fibre_dolfinx_rules"] = [ufl.Form(integrals) for integrals in groups.values()]
    return cache["fibre_dolfinx_rules"]


def split_by_integral_type(expr: ufl.Form) -> FormSum:
    """A form as a FormSum of one form per integral type (cells, exterior facets, interior
    facets): each its own kernel module, which compile_ahead can give to another rank. For a
    form whose kernels are large (the C0-IP bending Jacobian: its interior edges' kernel 29 s
    of gcc at -O1, the cells' 7 s, the clamped edges' 5 s, measured) one module would be one
    gcc process while the other rank waits."""
    groups: dict[str, list] = {}
    for integral in expr.integrals():
        groups.setdefault(integral.integral_type(), []).append(integral)
    return FormSum([ufl.Form(integrals) for integrals in groups.values()])


def allow_manifold_hessians() -> None:
    """FFCx 0.5.0 cannot compile a second derivative on a manifold (tdim 2, gdim 3):
    ``ir/elementtables.py`` counts the REFERENCE derivatives with the geometric dimension, so
    d²/dX1² is looked up as basix index (0, 2, 0) = 7 in a triangle table of 6 derivatives and
    grad(grad(u)) fails with "IndexError: index 7 is out of bounds for axis 0 with size 6" (first
    derivatives work by luck: their indices coincide). The fix cuts the counts to the
    topological dimension; it is idempotent (0.6+: fixed upstream, drop this)."""
    import ffcx.ir.elementtables as tables
    if getattr(tables.get_modified_terminal_element, "_manifold_fixed", False):
        return
    original = tables.get_modified_terminal_element

    def fixed(mt):
        result = original(mt)
        if result is not None:
            tdim = mt.terminal.ufl_domain().topological_dimension()
            if len(result.local_derivatives) > tdim:
                assert not any(result.local_derivatives[tdim:])
                result = result._replace(local_derivatives=tuple(result.local_derivatives[:tdim]))
        return result

    fixed._manifold_fixed = True
    tables.get_modified_terminal_element = fixed


class FormSum(list):
    """A form (or a block array of forms) given as a sum of parts compiled one by one: every
    part becomes its own kernels, and parts of the same structure (the plies of a laminate: the
    same integrand of other coefficients of the same elements, Constants for what differs)
    share one compiled kernel: an `Instance` of one `Template` (below), or else through FFCx's
    signature cache. One kernel of the whole sum would repeat the integrand per part: the
    Jacobian of a two-ply laminate took 8 times the compile time of one ply (79 s against
    10 s, measured cold)."""


_FORM_CLASS = type("Form", (fem.FormMetaClass, _cpp.fem.Form_float64), {})
_INTEGRAL_TYPES = {"cell": _cpp.fem.IntegralType.cell,
                   "exterior_facet": _cpp.fem.IntegralType.exterior_facet,
                   "interior_facet": _cpp.fem.IntegralType.interior_facet,
                   "vertex": _cpp.fem.IntegralType.vertex}


class _Compiled:
    """One UFL form's compiled kernels (0.5.2: what fem.form does, kept apart from the dolfinx
    Form it makes, so that further Forms of the same kernels take other coefficients): the
    ufcx form, its argument spaces, its coefficients in the kernel's order (ufcx's
    original_coefficient_position into the form's coefficients) and its constants in the
    form's order (UFL's and the kernel's)."""

    def __init__(self, expr: ufl.Form, jit_options: dict | None):
        (domain, subdomains), = expr.subdomain_data().items()   # one mesh (as fem.form)
        self.mesh = domain.ufl_cargo()
        self.ufcx, self.module, self.code = jit.ffcx_jit(
            self.mesh.comm, expr, form_compiler_params=_FORM_COMPILER_OPTIONS,
            jit_params=jit_options or {})
        self.spaces = [a.ufl_function_space() for a in expr.arguments()]
        original = expr.coefficients()
        self.coefficients = [original[self.ufcx.original_coefficient_position[i]]
                             for i in range(self.ufcx.num_coefficients)]
        self.constants = list(expr.constants())
        self.subdomains = {t: subdomains.get(name) for name, t in _INTEGRAL_TYPES.items()}

    def instance(self, substitute: dict | None = None):
        """A dolfinx Form of these kernels; `substitute`: {id(x): y} for the spaces,
        Functions and Constants of the compiled form to be replaced (by ones of the same
        element or shape)."""
        s = substitute or {}

        def get(x):
            return s.get(id(x), x)._cpp_object
        return _FORM_CLASS(self.ufcx, [get(V) for V in self.spaces],
                           [get(c) for c in self.coefficients], [get(c) for c in self.constants],
                           self.subdomains, self.mesh, self.module.ffi, self.code)


class Template:
    """A UFL form compiled once (one kernel per quadrature rule: split_by_quadrature), whose
    `Instance`s are dolfinx Forms of the same kernels with other coefficients: the plies of a
    laminate without UFL's processing, FFCx's signature or a JIT lookup per ply."""

    def __init__(self, expr: ufl.Form):
        self.expr = expr
        self._rules: dict[tuple, list[_Compiled]] = {}
        self.compilations = 0           # the UFL forms compiled (looked up): one per rule

    def rules(self, jit_options: dict | None = None) -> list[_Compiled]:
        key = tuple(sorted((jit_options or {}).items()))
        if key not in self._rules:
            self._rules[key] = [_Compiled(sub, jit_options)
                                for sub in split_by_quadrature(self.expr)]
            self.compilations += len(self._rules[key])
        return self._rules[key]

    def coefficients(self) -> list:
        """The form's coefficients (one traversal, kept)."""
        if not hasattr(self, "_coefficients"):
            self._coefficients = list(self.expr.coefficients())
        return self._coefficients

    def arguments(self) -> list:
        """The test and trial functions, by number."""
        return sorted(self.expr.arguments(), key=lambda a: a.number())


class Instance:
    """The template's form with other coefficients: `substitute` {id(x): y} maps the spaces,
    Functions and Constants of the template's form that differ (a ply's for another ply's;
    the others are shared). Same element and shape for every pair: the kernel is the same."""

    def __init__(self, template: Template, substitute: dict):
        self.template, self.substitute = template, substitute

    def forms(self, jit_options: dict | None = None) -> list:
        return [rule.instance(self.substitute) for rule in self.template.rules(jit_options)]

    def argument_spaces(self) -> list:
        return [self.substitute.get(id(V), V) for V in
                (a.ufl_function_space() for a in self.template.arguments())]


#: the compiled UFL forms (FFCx JIT calls, cached or not) since the process began: a count the
#: laminate's ply-count test reads
COMPILATIONS = {"forms": 0}


def ufl_forms_by_rule(expr, jit_options: dict | None = None) -> list[ufl.Form]:
    """The UFL forms forms_by_rule(expr) will compile (for compile_ahead): an Instance's
    template's only if it is not compiled yet; a block array's (list of rows, dict, BlockSum)
    those of its blocks."""
    if isinstance(expr, (FormSum, list, tuple)):
        return [f for part in expr for f in ufl_forms_by_rule(part, jit_options)]
    if isinstance(expr, dict):
        return [f for block in expr.values() for f in ufl_forms_by_rule(block, jit_options)]
    if expr is None:
        return []
    if isinstance(expr, Instance):
        key = tuple(sorted((jit_options or {}).items()))
        template = expr.template
        return [] if key in template._rules else split_by_quadrature(template.expr)
    return split_by_quadrature(expr)


def forms_by_rule(expr, jit_options: dict | None = None) -> list:
    """Compiled forms, one per quadrature rule, whose sum is `expr` (see split_by_quadrature);
    a FormSum: those of every part; an Instance: its template's."""
    if isinstance(expr, FormSum):
        return [f for part in expr for f in forms_by_rule(part, jit_options)]
    if isinstance(expr, Instance):
        before = expr.template.compilations
        forms = expr.forms(jit_options)
        COMPILATIONS["forms"] += expr.template.compilations - before
        return forms
    parts = split_by_quadrature(expr)
    COMPILATIONS["forms"] += len(parts)
    return [form(part, jit_options) for part in parts]


class BlockSum(FormSum):
    """A FormSum of sparse block arrays: every part a dict {(i, j): bilinear form} of an n × n
    array (a laminate's parts reach few of its blocks: full arrays cost n² per part)."""

    def __init__(self, parts: list[dict], n: int):
        super().__init__(parts)
        self.n = n


def _entries(part) -> list[tuple[int, int, object]]:
    """(i, j, block) of a block array's non-empty blocks (a list of rows or a dict)."""
    if isinstance(part, dict):
        return [(i, j, block) for (i, j), block in part.items() if block is not None]
    return [(i, j, block) for i, row in enumerate(part) for j, block in enumerate(row)
            if block is not None]


def _argument_spaces(block) -> tuple:
    """(test space, trial space) of a bilinear block: a form, an Instance or a FormSum."""
    if isinstance(block, FormSum):
        return _argument_spaces(block[0])
    if isinstance(block, Instance):
        return block.argument_spaces()
    test, trial = sorted(ufl.algorithms.extract_arguments(block), key=lambda a: a.number())
    return test.ufl_function_space(), trial.ufl_function_space()


def block_forms_by_rule(blocks, jit_options: dict | None = None) -> BlockArrays:
    """A block array of bilinear forms (or a FormSum of block arrays, a BlockSum) as a list of
    block arrays of compiled forms whose sum is the Jacobian: every block's integrals compiled
    one form per quadrature rule (split_by_quadrature), the m-th compiled form of every block
    in array m (None where a block has fewer). Forms compiled apart may share an array,
    whatever their rules: the FFCx trap concerns rules inside one kernel. A block may be an
    Instance or a FormSum (its parts compiled one by one)."""
    parts = list(blocks) if isinstance(blocks, FormSum) else [blocks]
    n = blocks.n if isinstance(blocks, BlockSum) else len(parts[0])
    compiled: dict[tuple, list] = {}
    tests, trials = {}, {}                  # the spaces of every block row and column
    for part in parts:
        for i, j, block in _entries(part):
            tests[i], trials[j] = _argument_spaces(block)
            compiled.setdefault((i, j), []).extend(forms_by_rule(block, jit_options))
    arrays = [[[None] * n for _ in range(n)]
              for _ in range(max(len(f) for f in compiled.values()))]
    rows = [set() for _ in arrays]          # the rows and columns every array reaches
    cols = [set() for _ in arrays]
    for (i, j), forms in compiled.items():
        for m, f in enumerate(forms):
            arrays[m][i][j] = f
            rows[m].add(i)
            cols[m].add(j)
    zeros: dict[int, object] = {}
    templates: dict[tuple, Template] = {}     # one zero kernel per element pair and mesh
    filled = []                               # (array, row, row) of the zero blocks
    for m, (array, reached_rows, reached_cols) in enumerate(zip(arrays, rows, cols,
                                                                strict=True)):
        # dolfinx's block assembly needs every row and column of a block array reached: an
        # array that misses one (a contact rule on the displacement only, a ply's part) gets a
        # zero diagonal block there, with a Constant 0 that UFL cannot simplify away
        for i in range(n):
            if array[i][i] is None and (i not in reached_rows or i not in reached_cols):
                if i not in zeros:
                    test, trial = tests[i], trials[i]
                    key = (id(test.mesh), test.ufl_element(), trial.ufl_element())
                    if key not in templates:
                        zero = fem.Constant(test.mesh, ScalarType(0.0))
                        dx = ufl.dx(domain=test.mesh, metadata={"quadrature_degree": 0})
                        templates[key] = Template(zero * ufl.inner(
                            ufl.TrialFunction(trial), ufl.TestFunction(test)) * dx)
                    template = templates[key]
                    V, W = (a.ufl_function_space() for a in template.arguments())
                    zeros[i], = forms_by_rule(Instance(template, {id(V): test, id(W): trial}),
                                              jit_options)
                array[i][i] = zeros[i]
                filled.append((m, i, i))
    entries = sorted([(m, i, j) for (i, j), forms in compiled.items()
                      for m in range(len(forms))] + filled)
    return BlockArrays(arrays, [(i, j, arrays[m][i][j]) for m, i, j in entries],
                       {id(z) for z in zeros.values()})


class BlockArrays(list):
    """block_forms_by_rule's block arrays; `entries`: their blocks (i, j, form), array by array
    and row-major (the order of a block assembly of every array); `zeros`: the ids of the zero
    blocks among them (for the sparsity only: a one-pass assembly skips them)."""

    def __init__(self, arrays: list, entries: list[tuple], zeros: set[int]):
        super().__init__(arrays)
        self.entries, self.zeros = entries, zeros


def block_pattern(parts: list[list[list]]) -> list[list]:
    """For the sparsity of a block matrix: per block the first rule's form that has one, but a
    form with interior-facet integrals first (the C0-IP bending's: its pattern couples the dofs
    of neighbouring cells, a superset of a cell form's; taken from a cell form, the facet
    entries fell outside the matrix's pattern and Newton diverged)."""
    rows, cols = len(parts[0]), len(parts[0][0])
    if isinstance(parts, BlockArrays):
        candidates = [[[] for _ in range(cols)] for _ in range(rows)]
        for i, j, a in parts.entries:
            candidates[i][j].append(a)
    else:
        candidates = [[[p[i][j] for p in parts if p[i][j] is not None] for j in range(cols)]
                      for i in range(rows)]

    def pick(forms: list):
        facet = [f for f in forms if _cpp.fem.IntegralType.interior_facet in f.integral_types]
        return (facet or forms or [None])[0]
    return [[pick(candidates[i][j]) for j in range(cols)] for i in range(rows)]


def expression(expr, points: np.ndarray, jit_options: dict | None = None) -> fem.Expression:
    return fem.Expression(expr, points, jit_params=jit_options or {})


def interpolation_points(V: fem.FunctionSpace) -> np.ndarray:
    """0.10 turns this method into a property."""
    return V.element.interpolation_points()


# -- PETSc assembly ----------------------------------------------------------------------------


def create_vector(L) -> PETSc.Vec:
    return fem.petsc.create_vector(L)


def create_matrix(a) -> PETSc.Mat:
    return fem.petsc.create_matrix(a)


def create_vector_block(L: list) -> PETSc.Vec:
    return fem.petsc.create_vector_block(L)


def create_vector_from_maps(maps: list) -> PETSc.Vec:
    """A ghosted block vector from (IndexMap, block size) pairs (0.10: a petsc helper)."""
    return _cpp.fem.petsc.create_vector_block(maps)


def single_dof_map(comm) -> _cpp.common.IndexMap:
    """An index map with one global entry, owned by rank 0: the 'Real' space that 0.5.2 lacks
    (for a global scalar unknown such as a pressure under volume control)."""
    return _cpp.common.IndexMap(comm, 1 if comm.rank == 0 else 0)


def assemble_scalar(M) -> float:
    """This rank's share of a functional (sum over ranks yourself)."""
    return fem.assemble_scalar(M)


def create_matrix_block(a: list) -> PETSc.Mat:
    return fem.petsc.create_matrix_block(a)


def assemble_vector_into(b: PETSc.Vec, L) -> None:
    fem.petsc.assemble_vector(b, L)


def assemble_vector_array(b: np.ndarray, L) -> None:
    """Assemble into a local numpy array (owned + ghost entries)."""
    fem.assemble_vector(b, L)


def apply_lifting(b, a: list, bcs: list, x0: list, scale: float) -> None:
    """b ← b − scale·A(g − x0) (0.9+: keyword alpha=)."""
    if isinstance(b, np.ndarray):
        fem.apply_lifting(b, a, bcs=bcs, x0=x0, scale=scale)
    else:
        fem.petsc.apply_lifting(b, a, bcs=bcs, x0=x0, scale=scale)


def set_bc(b, bcs: list, x0=None, scale: float = 1.0) -> None:
    if isinstance(b, np.ndarray):
        fem.set_bc(b, bcs, x0, scale)
    else:
        fem.petsc.set_bc(b, bcs, x0, scale)


def assemble_matrix_into(A: PETSc.Mat, a, bcs: list) -> None:
    """Add a form's matrix into A (diagonal of constrained rows set to 1). The flush at the end
    lets another form add into A next: dolfinx ends with inserted diagonal values, and PETSc
    silently drops added values that follow inserted ones without a flush in between."""
    fem.petsc.assemble_matrix(A, a, bcs=bcs)
    A.assemble(PETSc.Mat.AssemblyType.FLUSH)


def assemble_matrix_block_into(A: PETSc.Mat, a: list, bcs: list) -> None:
    """The block version of assemble_matrix_into (with the same flush)."""
    fem.petsc.assemble_matrix_block(A, a, bcs=bcs)
    A.assemble(PETSc.Mat.AssemblyType.FLUSH)


def block_index_sets(spaces: list) -> list[PETSc.IS]:
    """The local index sets of a block matrix's blocks (rows = columns: square blocks)."""
    return _cpp.la.petsc.create_index_sets(block_maps(spaces))


def assemble_matrix_blocks_into(A: PETSc.Mat, entries: list[tuple[int, int, object]],
                                bcs: list, spaces: list, index_sets: list[PETSc.IS]) -> None:
    """Σ of the matrices of `entries` (i, j, compiled bilinear form) added into the block
    matrix A in one pass, then one flush and the diagonal of constrained rows set to 1 in every
    diagonal block: what assemble_matrix_block_into does for every block array whose blocks
    `entries` lists (0.5.2's _assemble_matrix_block_mat: assemble_matrix per block with the
    same Dirichlet conditions, insert_diagonal per diagonal block), without a flush, an
    extraction of the array's spaces and a diagonal per array. `spaces`, `index_sets`: the
    blocks' (block_index_sets)."""
    for i, j, a in entries:
        sub = A.getLocalSubMatrix(index_sets[i], index_sets[j])
        _cpp.fem.petsc.assemble_matrix(sub, a, _cpp.fem.pack_constants(a),
                                       _cpp.fem.pack_coefficients(a), bcs, True)
        A.restoreLocalSubMatrix(index_sets[i], index_sets[j], sub)
    A.assemble(PETSc.Mat.AssemblyType.FLUSH)
    for V, index_set in zip(spaces, index_sets, strict=True):
        sub = A.getLocalSubMatrix(index_set, index_set)
        _cpp.fem.petsc.insert_diagonal(sub, V._cpp_object, bcs, 1.0)
        A.restoreLocalSubMatrix(index_set, index_set, sub)
    A.assemble(PETSc.Mat.AssemblyType.FLUSH)


def block_maps(spaces: list) -> list:
    return [(V.dofmap.index_map, V.dofmap.index_map_bs) for V in spaces]


def get_local_vectors(x: PETSc.Vec, maps: list) -> list[np.ndarray]:
    """Owned + ghost parts of each block of a ghosted block vector."""
    return _cpp.la.petsc.get_local_vectors(x, maps)


def scatter_local_vectors(x: PETSc.Vec, arrays: list, maps: list) -> None:
    _cpp.la.petsc.scatter_local_vectors(x, arrays, maps)


def scatter_reverse_add(u: fem.Function) -> None:
    """Sum the ghost entries of u's local array into their owners, then refresh the ghosts
    (0.5.2: la.ScatterMode.add; 0.8+: la.InsertMode.add)."""
    u.x.scatter_reverse(la.ScatterMode.add)
    u.x.scatter_forward()


def function_vector(u: fem.Function) -> PETSc.Vec:
    """The PETSc vector of a Function (0.8+: u.x.petsc_vec)."""
    return u.vector


def bc_in_space(bc: fem.DirichletBCMetaClass, V: fem.FunctionSpace) -> bool:
    """Whether a Dirichlet condition acts on (a sub-space of) V (0.5.2: C++ space objects)."""
    return V._cpp_object.contains(bc.function_space)


def bc_owned_dofs(bc: fem.DirichletBCMetaClass, size_local: int) -> np.ndarray:
    """Unrolled (block-expanded) local dof indices of a Dirichlet condition, owned part only."""
    dofs, _ = bc.dof_indices()
    return dofs[dofs < size_local]


def _unroll(blocks: np.ndarray, V: fem.FunctionSpace, component: int | None) -> np.ndarray:
    """Block dofs → dofs of one component in V's unrolled numbering (what dirichletbc on V.sub
    expects). Done by hand because V.sub(i).collapse() segfaults in 0.5.2 on a rank that owns
    no cells (one-element meshes on 2 ranks)."""
    if component is None:
        return blocks
    bs = V.dofmap.index_map_bs
    return (np.asarray(blocks, dtype=np.int32) * bs + component).astype(np.int32)


def locate_dofs_geometrical(V: fem.FunctionSpace, component: int | None, marker) -> np.ndarray:
    """Dofs (in V's numbering) of the nodes where `marker(x)` holds, for one component or all."""
    return _unroll(fem.locate_dofs_geometrical(V, marker), V, component)


def locate_dofs_topological(V: fem.FunctionSpace, component: int | None, dim: int,
                            entities: np.ndarray) -> np.ndarray:
    return _unroll(fem.locate_dofs_topological(V, dim, entities), V, component)


def node_coordinates(V: fem.FunctionSpace) -> np.ndarray:
    """Coordinates (n_owned, 3) of V's owned nodes (blocks)."""
    return V.tabulate_dof_coordinates()[: V.dofmap.index_map.size_local]


def dirichletbc(value, dofs: np.ndarray, V: fem.FunctionSpace, component: int | None):
    space = V if component is None else V.sub(component)
    if isinstance(value, fem.Function):
        return fem.dirichletbc(value, dofs)
    return fem.dirichletbc(value, dofs, space)


# -- meshes ------------------------------------------------------------------------------------


def model_to_mesh(model, comm, rank: int, gdim: int):
    """(mesh, cell_tags, facet_tags); 0.10 returns a MeshData object instead of a tuple."""
    return gmshio.model_to_mesh(model, comm, rank, gdim=gdim)


def create_mesh(comm, cells: np.ndarray, x: np.ndarray, cell_type: str, gdim: int,
                degree: int = 1) -> dmesh.Mesh:
    """Mesh from raw arrays (0.10 swaps x and the element argument)."""
    cell = ufl.Cell(cell_type, geometric_dimension=gdim)
    domain = ufl.Mesh(ufl.VectorElement("Lagrange", cell, degree))
    return dmesh.create_mesh(comm, cells, x, domain)


def meshtags(msh: dmesh.Mesh, dim: int, entities: np.ndarray, values: np.ndarray):
    order = np.argsort(entities)
    return dmesh.meshtags(msh, dim, entities[order].astype(np.int32),
                          values[order].astype(np.int32))


def cell_midpoints(msh: dmesh.Mesh) -> np.ndarray:
    """The mean of each local cell's vertex coordinates (cells, 3) (owned and ghost)."""
    return msh.geometry.x[geometry_dofmap(msh)].mean(axis=1)


def owned_cells_at(msh: dmesh.Mesh, points: np.ndarray) -> np.ndarray:
    """For each point (n, 3) the owned cell of this rank containing it, or −1 (0.7+:
    geometry.bb_tree; 0.5.2: BoundingBoxTree, compute_collisions, compute_colliding_cells). A
    point on an edge or vertex lies in several cells: the one of lowest input index is taken,
    so that the choice does not depend on the partition nor on the local cell order."""
    tdim = msh.topology.dim
    owned = msh.topology.index_map(tdim).size_local
    tree = geometry.BoundingBoxTree(msh, tdim, np.arange(owned, dtype=np.int32))
    candidates = geometry.compute_collisions(tree, points)
    colliding = geometry.compute_colliding_cells(msh, candidates, points)
    original = np.asarray(original_cell_index(msh))
    cells = np.full(len(points), -1, dtype=np.int32)
    for i in range(len(points)):
        found = colliding.links(i)
        if len(found):
            cells[i] = found[np.argmin(original[found])]
    return cells


def original_cell_index(msh: dmesh.Mesh) -> np.ndarray:
    return msh.topology.original_cell_index


# -- output ------------------------------------------------------------------------------------


def xdmf_file(comm, path: str, mode: str = "w") -> io.XDMFFile:
    return io.XDMFFile(comm, path, mode)


def vtk_file(comm, path: str, mode: str = "w") -> io.VTKFile:
    return io.VTKFile(comm, path, mode)


def xdmf_writes_all_dofs(V: fem.FunctionSpace) -> bool:
    """0.5.2's XDMF silently keeps only vertex values of a field whose degree exceeds the
    mesh degree (0.7+ raises). Fields with all dofs at vertices, or cell-wise constant, are safe."""
    element = V.ufl_element()
    family = element.family()
    degree = element.degree()
    if family in ("Discontinuous Lagrange", "DG", "DQ") and degree == 0:
        return True
    return family in ("Lagrange", "Q", "CG") and degree == 1


# -- PETSc's event log (the linear solver's own timing) ----------------------------------------

#: the events the solver's timing split reads: the preconditioner's set-up (an LU factorisation:
#: MUMPS' analysis and numeric factorisation; an AMG hierarchy), the Krylov/triangular solves
#: (KSPSolve does not contain PCSetUp in PETSc 3.18), and the factorisations by phase
PETSC_EVENTS = ("PCSetUp", "KSPSolve", "MatLUFactorSym", "MatLUFactorNum")


def petsc_log_begin() -> None:
    """Start PETSc's default event log (idempotent; costs a counter per event)."""
    if not PETSc.Log.isActive():
        PETSc.Log.begin()


def petsc_event_totals(names=PETSC_EVENTS) -> dict[str, tuple[int, float]]:
    """{event: (count, seconds)} on this rank since the log began. petsc4py 3.18:
    `Log.Event(name)` returns the registered event of that name; `getPerfInfo()` is the
    main stage's totals (a dict with 'count' and 'time')."""
    totals = {}
    for name in names:
        info = PETSc.Log.Event(name).getPerfInfo()
        totals[name] = (int(info["count"]), float(info["time"]))
    return totals


MUMPS_ORDERINGS = {0: "AMD", 1: "given", 2: "AMF", 3: "SCOTCH", 4: "PORD", 5: "METIS", 6: "QAMD",
                   7: "auto"}


def mumps_facts(ksp: PETSc.KSP) -> dict:
    """The ordering MUMPS actually used (INFOG(7): 'auto' and an unavailable METIS resolve to
    one of the others; INFOG(32) = 2 when the analysis ran in parallel: ICNTL(28) = 2), the
    entries of the factors (INFOG(29); negative: millions), the flops of the elimination
    (RINFOG(3)) and the memory of the factorisation (INFOG(22), MB, summed over ranks) of an LU
    by MUMPS; {} for any other preconditioner."""
    try:
        pc = ksp.getPC()
        if pc.getType() not in ("lu", "cholesky") or pc.getFactorSolverType() != "mumps":
            return {}
        F = pc.getFactorMatrix()
        return {"ordering": MUMPS_ORDERINGS.get(F.getMumpsInfog(7), str(F.getMumpsInfog(7))),
                "parallel_analysis": F.getMumpsInfog(32) == 2,
                "factor_entries": F.getMumpsInfog(29), "factor_flops": F.getMumpsRinfog(3),
                "factor_memory_mb": F.getMumpsInfog(22)}
    except PETSc.Error:
        return {}


keep_sigint_from_gmsh()                  # dolfinx.io.gmshio imported gmsh above
