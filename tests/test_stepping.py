"""Cut-back and give-up: a load path past a limit point keeps its last converged state."""

import json
import math

import pytest
from mpi4py import MPI
from scipy.optimize import brentq
from util import COMM, cli_per_rank, demo_raw, run_raw

from fibre_dolfinx.errors import StepFailure
from fibre_dolfinx.runner import Simulation
from fibre_dolfinx.scene import DEFAULT_SCENE, load_scene, read_toml
from fibre_dolfinx.step_files import read_steps

LIMIT = 1.0 / (3.0 * math.sqrt(3.0))       # the SVK nominal-stress minimum, E = 1 MPa
FORCE = 0.25                              # N on a unit cross-section: beyond the limit


def stretch(load: float) -> float:
    """The stable homogeneous solution λ(λ² − 1)/2 = −load (λ between 1/√3 and 1)."""
    return brentq(lambda lam: lam * (lam * lam - 1.0) / 2.0 + load, 1.0 / math.sqrt(3.0), 1.0)


def test_gives_up_at_the_limit_keeping_the_last_state(shared_tmp):
    scene = load_scene(None, None, raw=demo_raw("svk_compression_limit.toml"))
    simulation = Simulation(scene, COMM)
    with pytest.raises(StepFailure) as failure:
        simulation.run(shared_tmp, quiet=True)
    summary = simulation.summary
    assert summary["status"] == "failed" and "gave up" in summary["message"]
    converged = [s for s in summary["steps"] if s["converged"]]
    failed = [s for s in summary["steps"] if not s["converged"]]
    assert failed and all(s["reason"] == "DIVERGED_MAX_IT" for s in failed)
    last = converged[-1]["load_factor"]
    # it stops within the smallest increment (1/4/2**5) below the limit load factor
    limit_factor = LIMIT / FORCE
    assert limit_factor - 2 * 0.25 / 2 ** 5 < last < limit_factor
    assert failure.value.load_factor == last
    # the kept state is the equilibrium at that load (homogeneous: exact to solver tolerance)
    u_top = converged[-1]["probes"]["top_displacement"]
    assert abs(u_top - (stretch(FORCE * last) - 1.0)) < 1e-9
    local = simulation.problem.u.x.array
    lowest = COMM.allreduce(local.min() if len(local) else math.inf, op=MPI.MIN)
    assert abs(lowest - u_top) < 1e-12                   # and the functions hold that state
    # its outputs: the displacement file holds exactly the converged steps
    assert len(read_steps(shared_tmp / "displacement.xdmf")) == len(converged)
    on_disk = json.loads((shared_tmp / "summary.json").read_text())
    assert on_disk["status"] == "failed" and on_disk["steps"][-1]["converged"] is False


def test_cli_gives_up_with_status_3_on_every_rank(shared_tmp):
    out = shared_tmp / "out"
    status, errors, _ = cli_per_rank(["run", "demos/svk_compression_limit.toml",
                                      "--out", str(out)], ranks=2)
    assert status == {0: 3, 1: 3}, status
    assert len(errors[0]) == 1 and errors[0][0].startswith("fibre-dolfinx: gave up at load")
    assert json.loads((out / "summary.json").read_text())["status"] == "failed"


def test_extrapolating_predictor_saves_iterations(shared_tmp):
    """Starting each step from the secant extrapolation of the last two converged states
    (steps.predictor = "extrapolate") reaches the same state in fewer Newton iterations on the
    default bias extension (measured: 41 → 36 iterations in 8 steps)."""
    quiet = ["output.fields=false", "output.plots=false"]
    runs = {p: run_raw(read_toml(DEFAULT_SCENE), shared_tmp / p, quiet + [f"steps.predictor={p}"])
            for p in ("none", "extrapolate")}
    its = {p: sum(len(s["iterations"]) - 1 for s in r["steps"]) for p, r in runs.items()}
    assert its["extrapolate"] < its["none"], its
    for name, value in runs["none"]["steps"][-1]["probes"].items():
        other = runs["extrapolate"]["steps"][-1]["probes"][name]
        assert abs(other - value) <= 1e-8 * max(1.0, abs(value)), name     # solver tolerance
