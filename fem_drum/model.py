"""The physics of the Puri–Hayakawa model, as UFL expressions.

Dimensionless eq. (16) of the paper with D = K = 1 and q = R² − x²:

    ∂ψ/∂t = ∇·[(1 − ψ²) ∇μ],
    μ = f′(ψ) − ∇²ψ,   f′(ψ) = artanh ψ − s(ψ, x),
    s(ψ, x) = a q + (b + c q) ψ + d q ψ² + e q ψ³      (the slope drive).

The free energy  F[ψ] = ∫ f(ψ) + ½|∇ψ|²  with
    f(ψ) = ½[(1+ψ)ln(1+ψ) + (1−ψ)ln(1−ψ)] − a q ψ − (b + c q) ψ²/2 − d q ψ³/3 − e q ψ⁴/4
is non-increasing along solutions, and ∫ψ is conserved (no-flux walls, periodic axis).

Which terms exist is decided here from the scene: a coefficient that is zero is not
assembled at all (e.g. a = 0: no radial drive; d = e = 0 in the simplified model).
"""

from __future__ import annotations

from dataclasses import dataclass

import ufl

from fem_drum.scene import Model


def artanh(psi):
    return 0.5 * ufl.ln((1 + psi) / (1 - psi))


@dataclass(frozen=True)
class Physics:
    """The terms of the model present in a scene, with the drum half-width R."""

    R: float
    a: float
    b: float
    c: float
    d: float
    e: float

    @classmethod
    def from_scene(cls, model: Model, R: float) -> Physics:
        return cls(R=R, a=model.a, b=model.b, c=model.c_value, d=model.d, e=model.e)

    def q(self, x):
        """q = R² − x², x the radial coordinate (UFL or NumPy)."""
        return self.R**2 - x**2

    def terms(self) -> list[str]:
        """Names of the terms that are assembled (for logs and tests)."""
        names = ["artanh", "gradient"]
        for name in ("a", "b", "c", "d", "e"):
            if getattr(self, name) != 0:
                names.append(name)
        return names

    def equation(self) -> str:
        """The equation solved, with only the active terms (for `fem-drum show`)."""
        q = f"q = {self.R**2:g} − x²"
        s = []
        if self.a:
            s.append(f"{self.a:g} q")
        lin = " + ".join(
            t for t in (f"{self.b:g}" if self.b else "", f"{self.c:g} q" if self.c else "") if t
        )
        if lin:
            s.append(f"({lin}) ψ" if "+" in lin or "q" in lin else f"{lin} ψ")
        if self.d:
            s.append(f"{self.d:g} q ψ²")
        if self.e:
            s.append(f"{self.e:g} q ψ³")
        drive = " − ".join(s)
        mu = "artanh ψ" + (f" − {drive}" if drive else "") + " − ∇²ψ"
        text = f"∂ψ/∂t = ∇·[(1 − ψ²) ∇μ],  μ = {mu}"
        if any(getattr(self, n) for n in ("a", "c", "d", "e")):
            text += f",  {q}"
        return text

    def drive(self, psi, x):
        """s(ψ, x) = a q + (b + c q) ψ + d q ψ² + e q ψ³, zero terms omitted."""
        q = self.q(x)
        out = 0
        if self.a:
            out = out + self.a * q
        if self.b or self.c:
            coeff = (self.b if self.b else 0) + (self.c * q if self.c else 0)
            out = out + coeff * psi
        if self.d:
            out = out + self.d * q * psi**2
        if self.e:
            out = out + self.e * q * psi**3
        return out

    def fprime(self, psi, x):
        """f′(ψ) = artanh ψ − s(ψ, x)."""
        return artanh(psi) - self.drive(psi, x)

    def potential(self, psi, x):
        """f(ψ), the local part of the free-energy density."""
        q = self.q(x)
        f = 0.5 * ((1 + psi) * ufl.ln(1 + psi) + (1 - psi) * ufl.ln(1 - psi))
        if self.a:
            f = f - self.a * q * psi
        if self.b or self.c:
            f = f - 0.5 * ((self.b if self.b else 0) + (self.c * q if self.c else 0)) * psi**2
        if self.d:
            f = f - self.d * q * psi**3 / 3
        if self.e:
            f = f - self.e * q * psi**4 / 4
        return f

    def mobility(self, psi):
        return 1 - psi**2
