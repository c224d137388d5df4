"""The "free-C" variant of the dynamics-informed regressor: C gets its own parameters.

    tau = M(q) qdd + C(q, qd) qd + D qd + K q + G(q) [+ F_c tanh(qd / w) + b]

- M(q): every entry (i, j), not only the upper triangle, on the basis: M_ij = sum_b theta_M[i,j,b] phi_b(q);
  symmetry is NOT built in: impose it with `symmetry_constraints` (theta_M[i,j] = theta_M[j,i]).
- C(q, qd)_ij = sum_k sum_b theta_C[i,j,k,b] phi_b(q) qd_k: its own parameters, not derived from M.
  Torques see only C qd, so C is not identified by data alone; `skew_constraints` imposes
  dM/dt - 2C skew-symmetric at sample states, which for n = 2 pins C down to the Christoffel C.
- D, K, G, Coulomb friction and offset as in `DynamicsInformedRegressor`.

This variant exists to show what the structure of the Christoffel regressor buys.
"""

from __future__ import annotations

import numpy as np

from mfid.regressors.dynamics_informed import DynamicsInformedRegressor

__all__ = ["FreeCoriolisRegressor"]

_ORDER = ("M", "C", "D", "K", "G", "coulomb", "offset")


class FreeCoriolisRegressor(DynamicsInformedRegressor):
    """Linear model with free M (n x n entries) and free C (n x n x n entries), each on the basis.

    Same constructor as `DynamicsInformedRegressor`: n joints, the basis (spec or object) and its
    keyword options as kwargs (damping, stiffness, coulomb, offset, coulomb_width, drop_collinear).
    Blocks: "M" (n^2 p_phi, row-major (i, j) then basis), "C" (n^3 p_phi, order (i, j, k) then
    basis), then D, K, G, coulomb, offset.
    """

    kind = "dynamics-informed-free-c"

    def __init__(self, n: int, basis="linear", **kwargs):
        super().__init__(n, basis, **kwargs)
        n, pb = self.n, self.basis.p
        sizes = {"M": n * n * pb, "C": n**3 * pb}
        kept = dict(self.blocks)
        self.blocks, start = {}, 0
        for name in _ORDER:
            if name in sizes or name in kept:
                size = sizes[name] if name in sizes else kept[name].stop - kept[name].start
                self.blocks[name] = slice(start, start + size)
                start += size
        self.p = start
        f = self.basis.names
        names = [f"M[{i + 1},{j + 1}]:{b}" for i in range(n) for j in range(n) for b in f]
        names += [f"C[{i + 1},{j + 1},{k + 1}]:{b}" for i in range(n) for j in range(n) for k in range(n)
                  for b in f]
        names += [nm for nm in self.parameter_names if not nm.startswith("M[")]
        self.parameter_names = names

    # --- regressor -----------------------------------------------------------------
    def regressor_batch(self, q, qd, qdd) -> np.ndarray:
        N, n, pb = q.shape[0], self.n, self.basis.p
        Y = np.zeros((N, n, self.p))
        phi = self.basis.phi_batch(q)  # (N, pb)
        eye = np.eye(n)
        # M: tau_i += phi_b qdd_j for parameter (i, j, b)
        Y[:, :, self.blocks["M"]] = np.einsum("ia,nj,nb->niajb", eye, qdd, phi).reshape(N, n, n * n * pb)
        # C: tau_i += phi_b qd_k qd_j for parameter (i, j, k, b)
        Y[:, :, self.blocks["C"]] = np.einsum("ia,nj,nk,nb->niajkb", eye, qd, qd, phi).reshape(N, n, n**3 * pb)
        # the remaining blocks are those of the parent regressor, placed at their new offsets
        rest = {k: v for k, v in self.blocks.items() if k not in ("M", "C")}
        if rest:
            parent = DynamicsInformedRegressor(n, self.basis, damping=self.damping, stiffness=self.stiffness,
                                               coulomb=self.coulomb, offset=self.offset,
                                               coulomb_width=self.coulomb_width, drop_collinear=self.drop_collinear)
            Yp = parent.regressor_batch(q, qd, qdd)
            for name, sl in rest.items():
                Y[:, :, sl] = Yp[:, :, parent.blocks[name]]
        return Y

    # --- evaluation ----------------------------------------------------------------
    def _tM(self, theta):
        return theta[self.blocks["M"]].reshape(self.n, self.n, self.basis.p)

    def _tC(self, theta):
        return theta[self.blocks["C"]].reshape(self.n, self.n, self.n, self.basis.p)

    def mass_matrix(self, theta, q) -> np.ndarray:
        """M(q) (n, n) or (N, n, n) [kg m^2]; symmetric only if the symmetry constraints hold."""
        theta = self._check_theta(theta)
        q, single = self._basis_q(q)
        M = np.einsum("ijb,nb->nij", self._tM(theta), self.basis.phi_batch(q))
        return M[0] if single else M

    def _dmass_batch(self, theta, q):
        _, dphi = self.basis.phi_dphi_batch(q)  # (N, pb, n)
        return np.einsum("ijb,nbk->nijk", self._tM(theta), dphi)

    def coriolis_matrix(self, theta, q, qd) -> np.ndarray:
        """C(q, qd)_ij = sum_k sum_b theta_C[i,j,k,b] phi_b(q) qd_k: (n, n) or (N, n, n) [N m s]."""
        theta = self._check_theta(theta)
        (q, qd), single = self._check_states(q=q, qd=qd)
        C = np.einsum("ijkb,nb,nk->nij", self._tC(theta), self.basis.phi_batch(q), qd)
        return C[0] if single else C

    def unpack(self, theta) -> dict[str, np.ndarray]:
        """Blocks of theta: "M" (n, n, p_phi), "C" (n, n, n, p_phi), others as in the parent."""
        theta = self._check_theta(theta)
        out = {"M": self._tM(theta).copy(), "C": self._tC(theta).copy()}
        for name, sl in self.blocks.items():
            if name in ("M", "C"):
                continue
            t = theta[sl]
            out[name] = t.reshape(self.n, self.basis.p).copy() if name == "G" else (
                self._sym(t) if name in ("D", "K") else t.copy())
        return out

    # --- linear constraints --------------------------------------------------------
    def symmetry_constraints(self) -> np.ndarray:
        """Rows E (n(n-1)/2 p_phi, p) with E theta = 0  <=>  theta_M[i,j] = theta_M[j,i]."""
        n, pb, off = self.n, self.basis.p, self.blocks["M"].start
        rows = []
        for i in range(n):
            for j in range(i + 1, n):
                for b in range(pb):
                    r = np.zeros(self.p)
                    r[off + (i * n + j) * pb + b] = 1.0
                    r[off + (j * n + i) * pb + b] = -1.0
                    rows.append(r)
        return np.array(rows).reshape(-1, self.p)

    def skew_constraints(self, q, qd) -> np.ndarray:
        """Rows E (S n(n+1)/2, p) with E theta = 0  <=>  N + N^T = 0 for N = dM/dt - 2C at the
        S states (q, qd) (S, n): entries (i <= j) of dM/dt + dM/dt^T - 2 (C + C^T)."""
        (q, qd), _ = self._check_states(q=q, qd=qd)
        S, n, pb = q.shape[0], self.n, self.basis.p
        phi, dphi = self.basis.phi_dphi_batch(q)
        dphi_dt = np.einsum("sbk,sk->sb", dphi, qd)  # (S, pb)
        iu, ju = np.triu_indices(n)
        E = np.zeros((S, iu.size, self.p))
        mo, co = self.blocks["M"].start, self.blocks["C"].start
        for r, (i, j) in enumerate(zip(iu, ju)):
            for a, c in ((i, j), (j, i)):  # Mdot_ij + Mdot_ji and C_ij + C_ji
                E[:, r, mo + (a * n + c) * pb + np.arange(pb)] += dphi_dt
                for k in range(n):
                    E[:, r, co + ((a * n + c) * n + k) * pb + np.arange(pb)] -= 2.0 * phi * qd[:, k:k + 1]
        return E.reshape(S * iu.size, self.p)
