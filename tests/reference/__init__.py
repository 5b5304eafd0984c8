"""Independent reference computations for the test suite (plain numpy; nothing from fibre_dolfinx).

Each module is a small, readable finite-element model of one of the thesis' verification
examples, written from the thesis' equations, with Newton's method on a complex-step (exact to
round-off) or hand-derived tangent. The tests import them (tests/ is on sys.path) and compare
fibre_dolfinx against what they compute; each module also runs on its own and prints its
results next to the thesis' tables:

    python3 tests/reference/appendix_c.py      # tables C.1, C.4 runs, eq. C.26
    python3 tests/reference/appendix_d.py      # table D.2
    python3 tests/reference/appendix_e.py      # table E.1
    python3 tests/reference/appendix_f.py      # table F.1
    python3 tests/reference/p2_triangle.py     # CMF blocks (eq. 3.7-3.10), P2/SQTR/CMF dynamics
"""
