"""What a restart may change in a scene, and the check that refuses the rest.

A checkpoint holds the state (ψ, μ, t and the step controller's memory) of one
discretised problem.  A restart may change what only decides how that state is carried
on, written or solved for — never what defines it:

- ``time.t_end``: run further (not before the checkpoint's time);
- ``time.dt``, ``dt_min``, ``dt_max``, ``adaptive``, ``tol``, ``rtol``, ``accuracy``:
  the step sizes of the remaining steps.  Backward Euler is a one-step method: the next
  step needs ψ, μ (and for the error estimate the last increment), all in the
  checkpoint, whatever sizes the earlier steps had.  BDF2 needs ψₙ₋₁ and Δtₙ₋₁ too, and
  its estimate one more increment (or the initial rate): the checkpoint holds them,
  and a larger new ``dt`` is reached by at most doubling per step (ω < 1 + √2);
- ``output.*``: output times, which fields and tables, checkpoint intervals, folder;
- ``solver.*``: Newton's and PETSc's settings and tolerances — they decide how
  accurately each step is solved, not which problem is.

Everything else is refused, naming the key: ``domain.*`` (the mesh and the space the
state lives on: R, L, h, degree, filling, mesh file…), ``model.*`` (the equation the
state evolves under, including the formulation), ``initial.*`` (the run's identity: a
restart does not start again), ``units`` (the state is dimensionless; the outputs
already written are in the old units) and ``time.scheme``/``time.theta`` (the
θ-method's state is not backward Euler's, and the series so far belongs to one scheme).
"""

from __future__ import annotations

from fem_drum.scene.errors import SceneError

MAY_CHANGE = {
    "time": {"t_end", "dt", "dt_min", "dt_max", "adaptive", "tol", "rtol", "accuracy"},
    "output": None,  # every key
    "solver": None,
}
_UNSET = object()


def restart_changes(old: dict, new: dict) -> list[tuple[str, object, object]]:
    """The (key, old value, new value) of every ``section.key`` that differs between two
    scenes' :meth:`Scene.to_dict` (a missing key or section is "unset")."""
    changes = []
    for section in sorted(set(old) | set(new), key=_section_order):
        a, b = old.get(section, _UNSET), new.get(section, _UNSET)
        if not isinstance(a, dict) or not isinstance(b, dict):
            if a != b:
                changes.append((section, a, b))
            continue
        for key in sorted(set(a) | set(b)):
            va, vb = a.get(key, _UNSET), b.get(key, _UNSET)
            if va != vb:
                changes.append((f"{section}.{key}", va, vb))
    return changes


def check_restart(old: dict, new: dict, where: str = "--restart") -> list[str]:
    """Refuse (:class:`SceneError`, naming the first such key) a change that a restart
    cannot make; return the keys that did change (allowed)."""
    allowed = []
    for key, a, b in restart_changes(old, new):
        section, _, name = key.partition(".")
        keys = MAY_CHANGE.get(section, set())
        if name and (keys is None or name in keys):
            allowed.append(key)
            continue
        hint = ""
        if key == "time.scheme" and new.get("time", {}).get("accuracy") is not None:
            hint = (
                f"; the time.accuracy presets choose {_show(b)} (runs written before they "
                f"did: set time.scheme = {_show(a)} to continue)"
            )
        raise SceneError(
            f"{where}: {key} = {_show(b)} differs from the run's {_show(a)}; a restart "
            f"continues the state it was written with: only {_allowed()} may change "
            f"(use a new -o folder for another {key}){hint}"
        )
    return allowed


def _allowed() -> str:
    parts = []
    for section, keys in MAY_CHANGE.items():
        parts.append(f"{section}.*" if keys is None else f"{section}.{{{','.join(sorted(keys))}}}")
    return ", ".join(parts)


def _show(value) -> str:
    return "(unset)" if value is _UNSET else repr(value)


def _section_order(name: str) -> tuple[int, str]:
    order = ["units", "domain", "model", "initial", "time", "output", "solver"]
    return (order.index(name) if name in order else len(order), name)
