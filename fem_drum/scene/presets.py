"""Accuracy presets of the [time] section.

Each preset promises a time error on two benchmark problems of docs/performance.md,
"Presets" (measured on the shared 2-core VM):

- 1D: the radial problem a = 0.03, b = 0.9, R = 4, P1 on h = 0.1, from ψ₀ = 0 to
  t = 10, max error against a Richardson-extrapolated BDF2 reference on the same mesh;
- 2D: the band break-up, max error of ψ at t = 1200 against a Richardson-extrapolated
  fixed-step BDF2 reference on the same mesh, in the Fig. 4 scene (L = 128, h = 0.5,
  seed 1) and on its shorter drum L = 32.

``tests/test_presets.py`` checks every promise (1D and L = 32; on Fig. 4 the reference
preset's 9.6e-5 is within the Fig. 4 reference's own error, 5.3e-5, of its promise).
Among the adaptive settings of fem-drum's own schemes that keep both, each is the one
with the fewest steps for the whole Fig. 4 run to t = 20000:

========== ============ ============================ ==================================
preset     promise 1D/2D measured 1D / L32 / Fig. 4   settings (steps to t = 20000)
========== ============ ============================ ==================================
draft      1e-2 / 1e-1  8.2e-4 / 2.6e-2 / 4.8e-2      BDF2 tol 1e-6, rtol 5e-2, Δt ≤ 200 (304)
default    1e-3 / 1e-2  1.4e-4 / 4.0e-3 / 7.2e-3      BDF2 tol 1e-6, rtol 5e-3, Δt ≤ 200 (624)
reference  1e-5 / 1e-4  3.5e-6 / 3.8e-5 / 9.6e-5      BDF2 tol 1e-7, rtol 0, Δt ≤ 2
========== ============ ============================ ==================================

In the break-up the growth of the axial modes (e^{σt}, σ ≈ 0.01) amplifies early errors:
the relative tolerance, which follows that growth, sets the error there; a cap on the
step does too, but then holds the step down through the long coarsening that follows.
"""

# Keys a preset sets; values given explicitly in the scene win (the promise then no
# longer applies).  "dt_max" is dimensionless (scaled by [units] in Scene.from_dict).
ACCURACY_PRESETS = {
    "draft": {"scheme": "bdf2", "adaptive": True, "tol": 1e-6, "rtol": 5e-2, "dt_max": 200.0},
    "default": {"scheme": "bdf2", "adaptive": True, "tol": 1e-6, "rtol": 5e-3, "dt_max": 200.0},
    "reference": {"scheme": "bdf2", "adaptive": True, "tol": 1e-7, "rtol": 0.0, "dt_max": 2.0},
}

# The promised max errors: (1D radial benchmark at t = 10, 2D break-up at t = 1200).
PROMISES = {"draft": (1e-2, 1e-1), "default": (1e-3, 1e-2), "reference": (1e-5, 1e-4)}
