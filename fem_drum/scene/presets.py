"""Accuracy presets of the [time] section.

Each preset promises a time error and is the fastest of fem-drum's own schemes
(backward Euler, BDF2; fixed or adaptive) that kept the promise on both benchmark
problems of docs/performance.md, "Presets" (measured on the shared 2-core VM):

- 1D: the radial problem a = 0.03, b = 0.9, R = 4, P1 on h = 0.1, from ψ₀ = 0 to
  t = 10, max error against a Richardson-extrapolated BDF2 reference on the same mesh
  (``tests/test_presets.py`` checks every promise);
- 2D: the Fig. 4 scene with L = 32 (h = 0.5, seed 1), max error of ψ at t = 1200 in
  the band break-up against a Richardson-extrapolated fixed-step BDF2 reference.

========== ================== ============= ===================================
preset     promise 1D / 2D     measured      settings
========== ================== ============= ===================================
draft      1e-2 / 5e-2         1.6e-3/2.1e-2 BDF2, tol 1e-2, rtol 1e-2, Δt ≤ 50
default    1e-3 / 1e-2         4.0e-4/3.5e-3 BDF2, tol 1e-4, rtol 1e-2, Δt ≤ 20
reference  1e-5 / 1e-4         3.5e-6/3.8e-5 BDF2, tol 1e-7, rtol 0, Δt ≤ 2
========== ================== ============= ===================================

The break-up amplifies early errors by the growth of the axial modes (e^{σt}), so there
the largest step, not the relative tolerance, sets the error: BDF2 with Δt ≤ 50
times it to 2e-2 in 75 steps, backward Euler with tol 1e-3, rtol 1e-2 to 0.2 in 86.
"""

# Keys a preset sets; values given explicitly in the scene win (the promise then no
# longer applies).  "dt_max" is dimensionless (scaled by [units] in Scene.from_dict).
ACCURACY_PRESETS = {
    "draft": {"scheme": "bdf2", "adaptive": True, "tol": 1e-2, "rtol": 1e-2, "dt_max": 50.0},
    "default": {"scheme": "bdf2", "adaptive": True, "tol": 1e-4, "rtol": 1e-2, "dt_max": 20.0},
    "reference": {"scheme": "bdf2", "adaptive": True, "tol": 1e-7, "rtol": 0.0, "dt_max": 2.0},
}

# The promised max errors: (1D radial benchmark at t = 10, 2D break-up at t = 1200).
PROMISES = {"draft": (1e-2, 5e-2), "default": (1e-3, 1e-2), "reference": (1e-5, 1e-4)}
