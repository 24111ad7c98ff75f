"""Independent references for the finite-element solver, NumPy/SciPy only (no DOLFINx,
no MPI):

    fd.py        explicit finite differences of eq. (16), 1D and 2D
    static.py    the static radial profile: the BVP (27)–(28) and a φ₁ + a² φ₂
    static_w.py  the static radial profile in w = artanh ψ by finite differences (saturated
                 states, 1 − |ψ| below double precision)
    adapters.py  a scene → the reference problem (grid, parameters, initial state)

The references keep their own few lines of the model on purpose; what they share with
the finite-element code is the scene (free surface, initial field) through the adapters.
"""
