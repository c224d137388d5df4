"""The one friction vocabulary: joint friction/actuator terms of the physical model, the default set,
and the parser every caller (regressor, pipeline, CLI, excitation design, validation) uses.

Per joint j::

    tau_friction_j = f_v qd_j + f_c tanh(qd_j / w) + f_0 [+ I_a qdd_j]

``"viscous"`` (f_v, N m s/rad), ``"coulomb"`` (f_c, N m, smoothed with the robot's width w),
``"offset"`` (f_0, N m) and ``"armature"`` (rotor inertia I_a, kg m^2).  Pure Python, no numpy.
"""

from __future__ import annotations

from mfid.errors import ModelError

__all__ = ["FRICTION_TERMS", "DEFAULT_FRICTION", "DEFAULT_FRICTION_SPEC", "parse_friction", "friction_spec"]

#: every term, in the order of their parameter blocks
FRICTION_TERMS = ("viscous", "coulomb", "offset", "armature")
#: the default friction set of identification, excitation design and validation
DEFAULT_FRICTION = ("viscous", "coulomb", "offset")
#: DEFAULT_FRICTION as the comma list the command line takes
DEFAULT_FRICTION_SPEC = ",".join(DEFAULT_FRICTION)


def parse_friction(friction) -> tuple[tuple[str, ...], bool]:
    """(terms, armature): the friction column blocks (a sub-tuple of ``FRICTION_TERMS[:3]``, in that
    order) and whether the armature column is wanted.

    Parameters
    ----------
    friction : a comma list (``"viscous,offset"``; ``""`` or ``"none"`` for none), a sequence of term
        names, or None (none).

    Raises ModelError naming the unknown terms.
    """
    if friction is None:
        items = []
    elif isinstance(friction, str):
        items = [t.strip() for t in friction.split(",") if t.strip() and t.strip() != "none"]
    else:
        items = list(friction)
    bad = [t for t in items if t not in FRICTION_TERMS]
    if bad:
        raise ModelError(f"unknown friction block(s) {bad}: expected a comma list of {', '.join(FRICTION_TERMS)} "
                         "(or 'none')")
    return tuple(t for t in FRICTION_TERMS[:3] if t in items), "armature" in items


def friction_spec(terms, armature: bool = False) -> list[str]:
    """The term names of a parsed friction set as a list (armature last), as model files store them.

    Parameters
    ----------
    terms : friction blocks, as :func:`parse_friction` returns them.
    armature : append ``"armature"``.
    """
    return list(terms) + (["armature"] if armature else [])
