"""A dependency-free C99 header of an identified model (physical or kinematics-free), for controllers.

The header (only ``<math.h>``; link with ``-lm``) declares, for ``MFID_N`` joints and arrays of doubles
in SI units (rad, rad/s, rad/s^2, N m, kg m^2), joints numbered from 0::

    void mfid_inverse_dynamics(const double *q, const double *qd, const double *qdd, double *tau);
        /* tau = M(q) qdd + C(q, qd) qd + G(q) + (the model's damping, stiffness and friction terms) */
    void mfid_mass_matrix(const double *q, double *M);     /* M (n x n), row-major */
    void mfid_coriolis(const double *q, const double *qd, double *c);   /* c = C(q, qd) qd */
    void mfid_gravity(const double *q, double *g);         /* G(q) */

and ``int mfid_extrapolating(const double *q)``: 1 when q lies outside the model's training region (the
padded box of training ranges or beyond the Mahalanobis bound, as ``ValidityRegion.outside``), else 0
(always 0 for a model without a validity region).

Every function is ``MFID_API``, by default ``static inline`` (include the header in as many translation
units as needed); ``#define MFID_API`` (empty) before including it gives external functions, e.g. to
build a shared library.  Internal names start with ``mfid_k_``.

- Physical models: a recursive Newton-Euler pass over the robot's kinematics (joint placements and axes
  from Pinocchio, :mod:`mfid.export.tree`) with the identified standard parameters; ``mfid_mass_matrix``
  is n Newton-Euler passes with unit accelerations (plus the armature) and is symmetric by construction;
  the inverse dynamics add ``armature qdd + fv qd + fc tanh(qd / w) + offset``.
- Dynamics-informed models: the basis phi(q) and its gradient (product basis: ``linear``, ``poly:D``,
  ``trig:D``), ``M(q)`` on the basis, ``C`` by Christoffel symbols of M (variant ``christoffel``) or its
  own coefficients (variant ``free-c``), ``G(q)`` on the basis, constant D and K, Coulomb
  ``F_c tanh(qd / w)`` and offset b, evaluated as :class:`~mfid.models.DynamicsInformedModel` does.

Parameters are written with 17 significant digits (``repr``), so the header reproduces the Python model
to rounding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mfid.errors import ModelError
from mfid.export._files import write_texts
from mfid.export.tree import body_tree
from mfid.models import DynamicsInformedModel, Model, PhysicalModel
from mfid.models.base import MAHALANOBIS_TAIL, RANGE_PADDING

__all__ = ["export_c", "c_header_text"]


def _c_float(x: float) -> str:
    x = float(x)
    if np.isnan(x):
        return "NAN"
    if np.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    text = repr(x)
    return text if any(ch in text for ch in ".en") else text + ".0"


def _initializer(values, depth: int = 0) -> str:
    """Brace initializer of an array; rows of a 2-D or deeper array on their own lines."""
    a = np.asarray(values)
    if a.ndim == 0:
        return str(int(a)) if np.issubdtype(a.dtype, np.integer) else _c_float(a)
    sep = ",\n" + "    " * (depth + 1) if a.ndim >= 2 else ", "
    inner = sep.join(_initializer(v, depth + 1) for v in a)
    return "{" + ("\n" + "    " * (depth + 1) + inner + "\n" + "    " * depth if a.ndim >= 2 else inner) + "}"


def _array(ctype: str, name: str, values, dims: str) -> str:
    return f"static const {ctype} {name}{dims} = {_initializer(values)};\n"


def _comment(text: str) -> str:
    """Text safe inside a C block comment (no comment start or end, one line)."""
    return " ".join(str(text).replace("/*", "/ *").replace("*/", "* /").split())


def _preamble(model: Model, guard: str, description: str) -> str:
    names = ", ".join(f"{k}: {nm}" for k, nm in enumerate(model.joint_names))
    training = {k: model.info[k] for k in ("method", "samples", "dataset") if k in model.info}
    return (
        f"/* Identified {model.kind} model of {_comment(description)}, written by mfid.\n"
        f" * Joints (index: name): {_comment(names)}.\n"
        " * SI units: q [rad or m], qd [rad/s], qdd [rad/s^2], tau, c, g [N m], M [kg m^2], row-major.\n"
        f" * Training: {_comment(training)}.\n"
        " * Dependency-free C99: only <math.h> (link with -lm).  MFID_API defaults to static inline;\n"
        " * #define MFID_API (empty) before including this header for external functions. */\n"
        f"#ifndef {guard}\n#define {guard}\n\n#include <math.h>\n\n"
        "#ifndef MFID_API\n#define MFID_API static inline\n#endif\n\n"
        f"#define MFID_N {model.n}\n\n"
    )


_CROSS = """static inline void mfid_k_cross(const double *a, const double *b, double *c)
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

"""

# Recursive Newton-Euler in each joint's frame.  Spatial motion (w, v): angular velocity and linear velocity
# of the frame origin; force (n, f): moment about the origin and force.  Body inertia from the standard
# parameters [m, h = m c, I about the origin]: momentum (I w + h x v, m v - h x w).
_RNEA = """static inline void mfid_k_rnea(const double *q, const double *qd, const double *qdd, int with_gravity,
                               double *tau)
{
    double R[MFID_N][9], p[MFID_N][3], w[MFID_N][3], v[MFID_N][3], dw[MFID_N][3], dv[MFID_N][3];
    double fa[MFID_N][3], fl[MFID_N][3];
    int i, r, k;
    for (i = 0; i < MFID_N; ++i) {
        const double *a = mfid_k_axis[i], *Rp = mfid_k_rotation[i], *P = mfid_k_inertial[i];
        const int par = mfid_k_parent[i];
        double RJ[9], wp[3] = {0.0, 0.0, 0.0}, vp[3] = {0.0, 0.0, 0.0}, dwp[3] = {0.0, 0.0, 0.0};
        double dvp[3] = {0.0, 0.0, 0.0}, t[3], u[3], sa[3], sl[3], hl[3], ha[3], l[3], an[3];
        const double h[3] = {P[1], P[2], P[3]};
        const double Io[9] = {P[4], P[5], P[7], P[5], P[6], P[8], P[7], P[8], P[9]};
        if (mfid_k_prismatic[i]) {
            for (r = 0; r < 9; ++r) RJ[r] = (r % 4 == 0) ? 1.0 : 0.0;
        } else {  /* Rodrigues: cos q I + sin q [a]x + (1 - cos q) a a^T */
            const double c = cos(q[i]), s = sin(q[i]);
            for (r = 0; r < 3; ++r)
                for (k = 0; k < 3; ++k) RJ[3 * r + k] = (1.0 - c) * a[r] * a[k] + (r == k ? c : 0.0);
            RJ[1] -= s * a[2]; RJ[2] += s * a[1]; RJ[3] += s * a[2];
            RJ[5] -= s * a[0]; RJ[6] -= s * a[1]; RJ[7] += s * a[0];
        }
        for (r = 0; r < 3; ++r) {
            for (k = 0; k < 3; ++k)
                R[i][3 * r + k] = Rp[3 * r] * RJ[k] + Rp[3 * r + 1] * RJ[3 + k] + Rp[3 * r + 2] * RJ[6 + k];
            p[i][r] = mfid_k_translation[i][r];
            if (mfid_k_prismatic[i]) p[i][r] += (Rp[3 * r] * a[0] + Rp[3 * r + 1] * a[1] + Rp[3 * r + 2] * a[2]) * q[i];
        }
        if (par >= 0) {
            for (r = 0; r < 3; ++r) { wp[r] = w[par][r]; vp[r] = v[par][r]; dwp[r] = dw[par][r]; dvp[r] = dv[par][r]; }
        } else if (with_gravity) {
            for (r = 0; r < 3; ++r) dvp[r] = -mfid_k_gravity[r];
        }
        /* into this frame: angular R^T x, linear R^T (x_lin + x_ang x p) */
        mfid_k_cross(wp, p[i], t);
        mfid_k_cross(dwp, p[i], u);
        for (r = 0; r < 3; ++r) { t[r] += vp[r]; u[r] += dvp[r]; }
        for (r = 0; r < 3; ++r) {
            w[i][r] = R[i][r] * wp[0] + R[i][3 + r] * wp[1] + R[i][6 + r] * wp[2];
            v[i][r] = R[i][r] * t[0] + R[i][3 + r] * t[1] + R[i][6 + r] * t[2];
            dw[i][r] = R[i][r] * dwp[0] + R[i][3 + r] * dwp[1] + R[i][6 + r] * dwp[2];
            dv[i][r] = R[i][r] * u[0] + R[i][3 + r] * u[1] + R[i][6 + r] * u[2];
        }
        for (r = 0; r < 3; ++r) {
            sa[r] = mfid_k_prismatic[i] ? 0.0 : a[r] * qd[i];
            sl[r] = mfid_k_prismatic[i] ? a[r] * qd[i] : 0.0;
            w[i][r] += sa[r];
            v[i][r] += sl[r];
        }
        /* a_i = X a_parent + S qdd + v_i x (S qd) */
        mfid_k_cross(w[i], sa, t);
        for (r = 0; r < 3; ++r) dw[i][r] += t[r] + (mfid_k_prismatic[i] ? 0.0 : a[r] * qdd[i]);
        mfid_k_cross(w[i], sl, t);
        mfid_k_cross(v[i], sa, u);
        for (r = 0; r < 3; ++r) dv[i][r] += t[r] + u[r] + (mfid_k_prismatic[i] ? a[r] * qdd[i] : 0.0);
        /* f = I a + v x* (I v) */
        mfid_k_cross(h, w[i], t);
        mfid_k_cross(h, v[i], u);
        for (r = 0; r < 3; ++r) {
            hl[r] = P[0] * v[i][r] - t[r];
            ha[r] = Io[3 * r] * w[i][0] + Io[3 * r + 1] * w[i][1] + Io[3 * r + 2] * w[i][2] + u[r];
        }
        mfid_k_cross(h, dw[i], t);
        mfid_k_cross(h, dv[i], u);
        for (r = 0; r < 3; ++r) {
            l[r] = P[0] * dv[i][r] - t[r];
            an[r] = Io[3 * r] * dw[i][0] + Io[3 * r + 1] * dw[i][1] + Io[3 * r + 2] * dw[i][2] + u[r];
        }
        mfid_k_cross(w[i], hl, t);
        for (r = 0; r < 3; ++r) fl[i][r] = l[r] + t[r];
        mfid_k_cross(w[i], ha, t);
        mfid_k_cross(v[i], hl, u);
        for (r = 0; r < 3; ++r) fa[i][r] = an[r] + t[r] + u[r];
    }
    for (i = MFID_N - 1; i >= 0; --i) {
        const double *a = mfid_k_axis[i];
        const int par = mfid_k_parent[i];
        const double *f = mfid_k_prismatic[i] ? fl[i] : fa[i];
        tau[i] = a[0] * f[0] + a[1] * f[1] + a[2] * f[2];
        if (par >= 0) {  /* to the parent frame: f_p = R f, n_p = R n + p x (R f) */
            double Rf[3], Rn[3], t[3];
            for (r = 0; r < 3; ++r) {
                Rf[r] = R[i][3 * r] * fl[i][0] + R[i][3 * r + 1] * fl[i][1] + R[i][3 * r + 2] * fl[i][2];
                Rn[r] = R[i][3 * r] * fa[i][0] + R[i][3 * r + 1] * fa[i][1] + R[i][3 * r + 2] * fa[i][2];
            }
            mfid_k_cross(p[i], Rf, t);
            for (r = 0; r < 3; ++r) { fl[par][r] += Rf[r]; fa[par][r] += Rn[r] + t[r]; }
        }
    }
}

MFID_API void mfid_mass_matrix(const double *q, double *M)
{
    double zero[MFID_N], e[MFID_N], col[MFID_N];
    int i, j;
    for (i = 0; i < MFID_N; ++i) zero[i] = 0.0;
    for (j = 0; j < MFID_N; ++j) {
        for (i = 0; i < MFID_N; ++i) e[i] = (i == j) ? 1.0 : 0.0;
        mfid_k_rnea(q, zero, e, 0, col);
        for (i = 0; i <= j; ++i) M[i * MFID_N + j] = col[i] + (i == j ? mfid_k_armature[j] : 0.0);
    }
    for (i = 0; i < MFID_N; ++i)
        for (j = 0; j < i; ++j) M[i * MFID_N + j] = M[j * MFID_N + i];
}

MFID_API void mfid_coriolis(const double *q, const double *qd, double *c)
{
    double zero[MFID_N];
    int i;
    for (i = 0; i < MFID_N; ++i) zero[i] = 0.0;
    mfid_k_rnea(q, qd, zero, 0, c);
}

MFID_API void mfid_gravity(const double *q, double *g)
{
    double zero[MFID_N];
    int i;
    for (i = 0; i < MFID_N; ++i) zero[i] = 0.0;
    mfid_k_rnea(q, zero, zero, 1, g);
}

MFID_API void mfid_inverse_dynamics(const double *q, const double *qd, const double *qdd, double *tau)
{
    int i;
    mfid_k_rnea(q, qd, qdd, 1, tau);
    for (i = 0; i < MFID_N; ++i)
        tau[i] += mfid_k_armature[i] * qdd[i] + mfid_k_fv[i] * qd[i]
                  + mfid_k_fc[i] * tanh(qd[i] / mfid_k_coulomb_width) + mfid_k_offset[i];
}
"""


def _physical_text(model: PhysicalModel) -> str:
    bodies = body_tree(model)
    f = model.friction
    out = _preamble(model, "MFID_MODEL_H", f"the robot {model.robot.name}")
    out += ("/* Kinematics: joint i's frame at q_i = 0 is (rotation, row-major; translation [m]) in its parent's\n"
            " * frame; it rotates about (revolute) or slides along (prismatic) its axis.  Inertials: Pinocchio\n"
            " * order [m, m c_x, m c_y, m c_z, Ixx, Ixy, Iyy, Ixz, Iyz, Izz], about the joint frame's origin. */\n")
    out += _array("int", "mfid_k_parent", [b.parent for b in bodies], "[MFID_N]")
    out += _array("int", "mfid_k_prismatic", [int(b.kind == "prismatic") for b in bodies], "[MFID_N]")
    out += _array("double", "mfid_k_rotation", [b.rotation.ravel() for b in bodies], "[MFID_N][9]")
    out += _array("double", "mfid_k_translation", [b.translation for b in bodies], "[MFID_N][3]")
    out += _array("double", "mfid_k_axis", [b.axis for b in bodies], "[MFID_N][3]")
    out += _array("double", "mfid_k_inertial", [b.parameters for b in bodies], "[MFID_N][10]")
    out += _array("double", "mfid_k_gravity", model.robot.gravity_vector, "[3]")
    out += "/* friction: fv qd + fc tanh(qd / w) + offset; armature adds to M's diagonal */\n"
    for k in ("fv", "fc", "offset", "armature"):
        out += _array("double", f"mfid_k_{k}", f[k], "[MFID_N]")
    out += f"static const double mfid_k_coulomb_width = {_c_float(model.coulomb_width)};\n\n"
    return out + _CROSS + _RNEA


_BASIS = """static inline void mfid_k_basis(const double *q, double *phi, double dphi[MFID_P][MFID_N])
{
    double T[MFID_N][MFID_L], dT[MFID_N][MFID_L];
    int j, m, e;
    for (j = 0; j < MFID_N; ++j) {
{tables}
    }
    for (m = 0; m < MFID_P; ++m) {
        double pre[MFID_N + 1], suf = 1.0;
        pre[0] = 1.0;
        for (j = 0; j < MFID_N; ++j) pre[j + 1] = pre[j] * T[j][mfid_k_codes[m][j]];
        phi[m] = pre[MFID_N];
        for (j = MFID_N - 1; j >= 0; --j) {
            e = mfid_k_codes[m][j];
            dphi[m][j] = pre[j] * dT[j][e] * suf;
            suf *= T[j][e];
        }
    }
}

"""

_TABLES = {
    "poly": """        T[j][0] = 1.0;
        dT[j][0] = 0.0;
        for (e = 1; e < MFID_L; ++e) {
            T[j][e] = T[j][e - 1] * q[j];
            dT[j][e] = e * T[j][e - 1];
        }""",
    "trig": """        T[j][0] = 1.0; T[j][1] = cos(q[j]); T[j][2] = sin(q[j]);
        dT[j][0] = 0.0; dT[j][1] = -T[j][2]; dT[j][2] = T[j][1];""",
}

_DI_MASS = """MFID_API void mfid_mass_matrix(const double *q, double *M)
{
    double phi[MFID_P], dphi[MFID_P][MFID_N];
    int a, b, m;
    mfid_k_basis(q, phi, dphi);
    for (a = 0; a < MFID_N; ++a)
        for (b = 0; b < MFID_N; ++b) {
            const double *t = MFID_K_MROW(a, b);
            double s = 0.0;
            for (m = 0; m < MFID_P; ++m) s += t[m] * phi[m];
            M[a * MFID_N + b] = s;
        }
}

"""

_DI_CORIOLIS = {
    "christoffel": """/* Christoffel: C_ij = sum_k 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i) qd_k */
MFID_API void mfid_coriolis(const double *q, const double *qd, double *c)
{
    double phi[MFID_P], dphi[MFID_P][MFID_N], dM[MFID_N][MFID_N][MFID_N];
    int i, j, k, m;
    mfid_k_basis(q, phi, dphi);
    for (i = 0; i < MFID_N; ++i)
        for (j = 0; j < MFID_N; ++j)
            for (k = 0; k < MFID_N; ++k) {
                const double *t = MFID_K_MROW(i, j);
                double s = 0.0;
                for (m = 0; m < MFID_P; ++m) s += t[m] * dphi[m][k];
                dM[i][j][k] = s;
            }
    for (i = 0; i < MFID_N; ++i) {
        c[i] = 0.0;
        for (j = 0; j < MFID_N; ++j) {
            double Cij = 0.0;
            for (k = 0; k < MFID_N; ++k) Cij += 0.5 * (dM[i][j][k] + dM[i][k][j] - dM[j][k][i]) * qd[k];
            c[i] += Cij * qd[j];
        }
    }
}

""",
    "free-c": """/* free C: C_ij = sum_k sum_m theta_C[i][j][k][m] phi_m(q) qd_k */
MFID_API void mfid_coriolis(const double *q, const double *qd, double *c)
{
    double phi[MFID_P], dphi[MFID_P][MFID_N];
    int i, j, k, m;
    mfid_k_basis(q, phi, dphi);
    for (i = 0; i < MFID_N; ++i) {
        c[i] = 0.0;
        for (j = 0; j < MFID_N; ++j) {
            double Cij = 0.0;
            for (k = 0; k < MFID_N; ++k) {
                double s = 0.0;
                for (m = 0; m < MFID_P; ++m) s += mfid_k_C[i][j][k][m] * phi[m];
                Cij += s * qd[k];
            }
            c[i] += Cij * qd[j];
        }
    }
}

""",
}

_DI_REST = """MFID_API void mfid_gravity(const double *q, double *g)
{
    double phi[MFID_P], dphi[MFID_P][MFID_N];
    int i, m;
    mfid_k_basis(q, phi, dphi);
    for (i = 0; i < MFID_N; ++i) {
        double s = 0.0;
        for (m = 0; m < MFID_P; ++m) s += mfid_k_G[i][m] * phi[m];
        g[i] = s;
    }
}

MFID_API void mfid_inverse_dynamics(const double *q, const double *qd, const double *qdd, double *tau)
{
    double M[MFID_N * MFID_N], c[MFID_N], g[MFID_N];
    int i, j;
    mfid_mass_matrix(q, M);
    mfid_coriolis(q, qd, c);
    mfid_gravity(q, g);
    for (i = 0; i < MFID_N; ++i) {
        double s = c[i] + g[i];
        for (j = 0; j < MFID_N; ++j) s += M[i * MFID_N + j] * qdd[j];
{rest}
        tau[i] = s;
    }
}
"""


def _dynamics_informed_text(model: DynamicsInformedModel) -> str:
    reg, basis = model.regressor, model.regressor.basis
    blocks = model.parameters
    n = model.n
    if basis.family not in ("linear", "poly", "trig"):
        raise ModelError(f"basis {basis.spec!r} has no C translation: expected linear, poly:D or trig:D")
    family = "trig" if basis.family == "trig" else "poly"
    width = 3 if family == "trig" else basis.degree + 1
    out = _preamble(model, "MFID_MODEL_H", f"{n} joints (basis {basis.spec}, variant {model.variant})")
    out += (f"#define MFID_P {basis.p}  /* basis functions phi_m(q) = prod_j T_j[code[m][j]] */\n"
            f"#define MFID_L {width}  /* factors per joint: "
            f"{'1, cos q_j, sin q_j' if family == 'trig' else 'q_j^e, e = 0..D'} */\n\n")
    out += f"/* basis functions: {', '.join(basis.names)} */\n"
    out += _array("int", "mfid_k_codes", basis.codes, "[MFID_P][MFID_N]")
    if model.variant == "christoffel":
        iu = np.triu_indices(n)
        upper = np.zeros((n, n), dtype=np.intp)
        upper[iu] = np.arange(iu[0].size)
        upper[iu[1], iu[0]] = np.arange(iu[0].size)
        out += "/* M_ab(q) = sum_m theta_M[upper[a][b]][m] phi_m(q), upper-triangle rows (a <= b, row-major) */\n"
        out += _array("int", "mfid_k_upper", upper, "[MFID_N][MFID_N]")
        out += _array("double", "mfid_k_M", blocks["M"], f"[{iu[0].size}][MFID_P]")
        out += "#define MFID_K_MROW(a, b) (mfid_k_M[mfid_k_upper[a][b]])\n"
    else:
        out += "/* M_ab(q) = sum_m theta_M[a][b][m] phi_m(q) */\n"
        out += _array("double", "mfid_k_M", blocks["M"], "[MFID_N][MFID_N][MFID_P]")
        out += "#define MFID_K_MROW(a, b) (mfid_k_M[a][b])\n"
        out += _array("double", "mfid_k_C", blocks["C"], "[MFID_N][MFID_N][MFID_N][MFID_P]")
    out += "/* G_i(q) = sum_m theta_G[i][m] phi_m(q) */\n"
    out += _array("double", "mfid_k_G", blocks["G"], "[MFID_N][MFID_P]")
    rest = []
    for name, term in (("D", "qd"), ("K", "q")):
        if name in blocks:
            out += _array("double", f"mfid_k_{name}", blocks[name], "[MFID_N][MFID_N]")
            rest.append(f"        for (j = 0; j < MFID_N; ++j) s += mfid_k_{name}[i][j] * {term}[j];")
    if "coulomb" in blocks:
        out += _array("double", "mfid_k_coulomb", blocks["coulomb"], "[MFID_N]")
        out += f"static const double mfid_k_coulomb_width = {_c_float(reg.coulomb_width)};\n"
        rest.append("        s += mfid_k_coulomb[i] * tanh(qd[i] / mfid_k_coulomb_width);")
    if "offset" in blocks:
        out += _array("double", "mfid_k_offset", blocks["offset"], "[MFID_N]")
        rest.append("        s += mfid_k_offset[i];")
    out += "\n" + _BASIS.replace("{tables}", _TABLES[family]) + _DI_MASS + _DI_CORIOLIS[model.variant]
    return out + _DI_REST.replace("{rest}", "\n".join(rest))


_EXTRAPOLATING = """
/* 1 if q is outside the training region: outside [lower, upper] or (q - mean)^T P (q - mean) > limit */
MFID_API int mfid_extrapolating(const double *q)
{
    double d[MFID_N], d2 = 0.0;
    int i, j;
    if (!mfid_k_has_validity) return 0;
    for (i = 0; i < MFID_N; ++i) {
        if (q[i] < mfid_k_lower[i] || q[i] > mfid_k_upper_q[i]) return 1;
        d[i] = q[i] - mfid_k_mean[i];
    }
    for (i = 0; i < MFID_N; ++i)
        for (j = 0; j < MFID_N; ++j) d2 += d[i] * mfid_k_precision[i][j] * d[j];
    return d2 > mfid_k_d2_limit;
}
"""


def _validity_text(model: Model) -> str:
    """Tables and function of `mfid_extrapolating`, the same test as ValidityRegion.outside."""
    v, n = model.validity, model.n
    if v is None:
        lower, upper, mean, precision, limit = np.full(n, -np.inf), np.full(n, np.inf), np.zeros(n), np.eye(n), 0.0
    else:
        pad = RANGE_PADDING * np.maximum(v.q_max - v.q_min, 1e-3)
        lower, upper, mean = v.q_min - pad, v.q_max + pad, v.mean
        precision = np.linalg.inv(v.cov + np.eye(n) * (1e-6 + 1e-3 * np.trace(v.cov) / n))
        from scipy.stats import chi2  # lazy: scipy.stats is slow to import (CLI start-up)

        limit = chi2.isf(MAHALANOBIS_TAIL, n)
    out = f"\n/* training region ({'none' if v is None else f'{v.samples} training states'}) */\n"
    out += f"static const int mfid_k_has_validity = {int(v is not None)};\n"
    out += _array("double", "mfid_k_lower", lower, "[MFID_N]") + _array("double", "mfid_k_upper_q", upper, "[MFID_N]")
    out += _array("double", "mfid_k_mean", mean, "[MFID_N]")
    out += _array("double", "mfid_k_precision", precision, "[MFID_N][MFID_N]")
    return out + f"static const double mfid_k_d2_limit = {_c_float(limit)};\n" + _EXTRAPOLATING


def c_header_text(model: Model) -> str:
    """The C99 header of a physical or dynamics-informed model (module docstring).

    Raises ModelError for other model kinds."""
    if isinstance(model, PhysicalModel):
        body = _physical_text(model)
    elif isinstance(model, DynamicsInformedModel):
        body = _dynamics_informed_text(model)
    else:
        raise ModelError(f"a {model.kind} model has no C export: expected a physical or dynamics-informed model")
    return body + _validity_text(model) + "\n#endif\n"


def export_c(model: Model, path) -> Path:
    """Write the model's C99 header to ``path`` (e.g. ``model.h``); returns the path.  Raises ModelError for an unknown
    model kind, a directory, a missing folder or the model's own source URDF."""
    return write_texts(model, (path, c_header_text(model)))[0]
