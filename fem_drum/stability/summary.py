"""The text table of `fem-drum stability`: the steady state, the spectrum and (for a
periodic drum) the modes it holds."""

from __future__ import annotations

import numpy as np

from fem_drum.stability.diagrams import periodic_modes
from fem_drum.stability.spectrum import Dispersion, RadialStability


def report(problem: RadialStability, d: Dispersion, L: float | None = None) -> list[str]:
    """Lines of the `fem-drum stability` table."""
    p = problem.parameters()
    x, psi = d.x, d.psi_s
    lines = [
        f"parameters        a = {p['a']:g}, b = {p['b']:g}, c = {p['c']:g}, "
        f"R = {problem.domain.R:g}, mean = {problem.state.mean:g}; "
        f"P{problem.domain.degree}, {problem.domain.cells()[0]} cells",
        f"steady state      μ_s = {problem.state.mu:.8g} (C = {-problem.state.mu:.8g}), "
        f"ψ_s(0) = {np.interp(0.0, x, psi):+.6f}, ψ_s(±R) = {psi[0]:+.6f} / {psi[-1]:+.6f}, "
        f"{problem.state.iterations} Newton iterations",
    ]
    lists_modes = L is not None and d.k_cut > 0
    if problem.lumped:
        lines.append(
            "mass              lumped (vertex rule), as the scene's 2D time stepper"
            + ("; periodic modes at its k_h = 2 sin(k h_y/2)/h_y" if lists_modes else "")
        )
    if d.unknown == "w" and d.unknown_s is not None:  # saturated cores: ψ_s rounds to ±1
        from fem_drum.formulations.entropy import log10_gap_of_w

        w = d.unknown_s
        lines.append(
            f"unknown w = artanh ψ  w_s(0) = {np.interp(0.0, x, w):+.6g}, w_s(±R) = "
            f"{w[0]:+.6g} / {w[-1]:+.6g}, closest to ±1: 1 − |ψ_s| = "
            f"10^{np.min(log10_gap_of_w(w)):.2f}, largest jump of w in a cell "
            f"{np.max(np.abs(np.diff(w)), initial=0):.3g}"
        )
    lines += [
        f"necessary cond.   max_x [b + a q − 1/(1 − ψ_s²)] = {d.condition:+.6g} "
        f"({'holds' if d.condition > 0 else 'fails'})",
        f"radial stability  rightmost k = 0 rate {d.radial_rate:+.6g}"
        + (
            " (not found by the pencil; λ₀ > 0: no radial mode grows)"
            if np.isnan(d.radial_rate) and d.lambda0 > 0
            else ""
        ),
        f"λ_min(f″ − ∂²ₓ)   {d.lambda0:+.6g}"
        + (f" → band edge k_c = {d.k_cut:.6g}" if d.k_cut else "")
        + _lambda0_source(problem),
        _long_waves(problem, d),
    ]
    if d.k_cut > 0:
        lines.append(
            f"fastest mode      k* = {d.k_star:.6g}, λ* = 2π/k* = {d.wavelength:.6g}, "
            f"σ* = {d.sigma_star:.6g} (e-folding time {1 / d.sigma_star:.4g})"
        )
    lines.append(f"regime            {d.regime}")
    if lists_modes:
        modes = periodic_modes(problem, L, d.k_cut)
        best = int(modes["n"][np.argmax(modes["sigma"])])
        lines.append(
            f"periodic L = {L:g}  L/λ* = {L / d.wavelength:.2f}; fastest periodic mode n = {best}"
        )
        lines.append("   n          k        k_h      σ(k_h)")
        for n, k, kh, s in zip(modes["n"], modes["k"], modes["k_h"], modes["sigma"]):
            lines.append(f"  {n:2d}  {k:9.5f}  {kh:9.5f}  {s:+.6g}")
    if d.k.size:
        lines.append("   k          σ_max(k)")
        lines.extend(f"  {k:9.5f}  {s:+.6g}" for k, s in zip(d.k, d.sigma))
    return lines


def _lambda0_source(problem: RadialStability) -> str:
    """How λ₀ was computed, where it is not the pencil's."""
    used = problem.lambda0_used()
    if used == "walls":
        return " (saturated cores as walls)"
    if used != "contacts":
        return ""
    fitted = problem.contacts()
    st = fitted.state
    places = ", ".join(f"{x:+.8g}" for x in st.contacts)
    return (
        f" (contacts placed: x_c = {places}; μ_s = {st.mu:.10g} on {st.cells} fitted cells"
        + ("" if fitted.converged else ", not settled")
        + ")"
    )


def _long_waves(problem: RadialStability, d: Dispersion) -> str:
    """σ/k² as k → 0: the whole drum's, or each free region's where the cores (no
    current) keep the regions' masses apart (contacts placed)."""
    text = f"long waves        dμ_s/dmean = {d.mu_slope:+.6g}, σ/k² → "
    if problem.lambda0_used() != "contacts":
        return text + f"{d.long_wave_slope:+.6g}"
    slopes = problem.contacts().state.long_wave_slopes(problem.numpy_drive()[1])
    values = ", ".join(f"{v:+.6g}" for v in slopes)
    return f"{text}{values} (each free region: no current through the cores)"
