"""Exact scattering by small perfectly conducting targets (boundary elements, bempp-cl): a second reference.

The FDTD cross-check (gprMax) stair-cases curved metal on its grid; this module solves the same scattering
problem by the electric-field integral equation (EFIE) on a triangulated surface (bempp-cl 0.4, RWG basis,
SNC test space, dense LU), in a homogeneous lossless host of relative permittivity `eps_host`:
- `pec_cylinder_grid`: closed, outward-oriented triangulation of a finite circular cylinder (side and two flat
  end caps), axis horizontal along `yaw_deg` (0 = ENU x), centred at `centre_enu`.
- `sphere_grid`: a regularly refined sphere (for the check against the Mie series).
- `plane_wave_backscatter`: far-field backscatter amplitude F of a unit plane wave travelling down (-z), so
  that sigma = 4 pi |F|^2 (checked against the Mie series of a PEC sphere in the tests).
- `dipole_scattered_field`: scattered E along the source polarisation at a receiver point for a Hertzian dipole
  (current moment I dl = `dipole_length` x 1 A, all near-field terms) at the transmitter: the quantity a
  gprMax trace holds per unit source current, target echo only.
Time convention of the returned values: exp(+j omega t) (the ray model's and the spectra's; bempp works in
exp(-i omega t), the results are conjugated). Units SI; positions local ENU [m].
Cost: a dense EFIE of N ~ 1.5 x (triangles) unknowns: ~20 s for a 1,000-unknown model on this machine; meant
for cross-checks of targets a few wavelengths in size, not for synthesis.
"""

from __future__ import annotations

import contextlib
import io
import math

import numba
import numpy as np
import scipy.linalg

from gprsar.scene import C0, MU0


def _bempp():
    """bempp-cl's api module (imported lazily; it prints a notice about gmsh, which is not needed here)."""
    with contextlib.redirect_stdout(io.StringIO()):
        import bempp_cl.api as bempp
    return bempp


def cylinder_mesh(radius: float, length: float, h: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices [3, V] m, triangles [3, T]) of a closed cylinder along x centred at 0, edges <= ~h [m]."""
    if radius <= 0 or length <= 0 or h <= 0:
        raise ValueError(f"radius, length and h must be > 0, got {radius}, {length}, {h}")
    nth = max(12, math.ceil(2 * math.pi * radius / h))
    nx = max(2, math.ceil(length / h))
    nr = max(1, math.ceil(radius / h))
    th = 2 * math.pi * np.arange(nth) / nth
    verts: list[tuple[float, float, float]] = []
    tris: list[tuple[int, int, int]] = []

    def ring(x: float, r: float) -> list[int]:
        start = len(verts)
        verts.extend((x, r * math.cos(t), r * math.sin(t)) for t in th)
        return list(range(start, start + nth))

    side = [ring(-length / 2 + length * j / nx, radius) for j in range(nx + 1)]
    for j in range(nx):
        for i in range(nth):
            i1 = (i + 1) % nth
            tris += [(side[j][i], side[j + 1][i], side[j + 1][i1]), (side[j][i], side[j + 1][i1], side[j][i1])]
    for outer, x in ((side[-1], length / 2), (side[0], -length / 2)):
        rings = [outer] + [ring(x, radius * r / nr) for r in range(nr - 1, 0, -1)]
        verts.append((x, 0.0, 0.0))
        centre = len(verts) - 1
        for k in range(len(rings) - 1):
            for i in range(nth):
                i1 = (i + 1) % nth
                a, b = rings[k], rings[k + 1]
                tris += [(a[i], a[i1], b[i1]), (a[i], b[i1], b[i])]
        tris += [(rings[-1][i], rings[-1][(i + 1) % nth], centre) for i in range(nth)]
    V = np.array(verts, dtype=np.float64).T
    T = np.array(tris, dtype=np.uint32).T
    # orient every triangle outwards (normal along the radial direction on the side, along +-x on the caps)
    P = V[:, T]
    nrm = np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], axis=0)
    cen = P.mean(axis=1)
    out = cen.copy()
    out[0] = np.where(np.abs(cen[0]) > length / 2 - 1e-9 * length, cen[0], 0.0)
    flip = np.sum(nrm * out, axis=0) < 0
    T[1, flip], T[2, flip] = T[2, flip].copy(), T[1, flip].copy()
    return V, T


def pec_cylinder_grid(radius: float, length: float, h: float, centre_enu=(0.0, 0.0, 0.0), yaw_deg: float = 0.0):
    """bempp Grid of a closed cylinder (radius, length, edge ~h [m]), axis along yaw [deg] from ENU x."""
    V, T = cylinder_mesh(radius, length, h)
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    V = np.array([c * V[0] - s * V[1], s * V[0] + c * V[1], V[2]]) + np.asarray(centre_enu, float)[:, None]
    return _bempp().Grid(V, T)


def sphere_grid(radius: float, level: int = 3):
    """bempp Grid of a sphere of radius [m] centred at 0 (regular refinement `level`: 8 x 4^level triangles)."""
    g = _bempp().shapes.regular_sphere(level)
    return _bempp().Grid(g.vertices * float(radius), g.elements)


@numba.njit(cache=True)
def _tangential_trace(ex, ey, ez, n, result):
    """result = E x n, the EFIE's right-hand side for the incident field E at a point with normal n."""
    result[0] = ey * n[2] - ez * n[1]
    result[1] = ez * n[0] - ex * n[2]
    result[2] = ex * n[1] - ey * n[0]


def _solve(grid, k: float, trace_fun):
    """RWG coefficients of the EFIE solution for the incident tangential trace `trace_fun`."""
    bempp = _bempp()
    rwg = bempp.function_space(grid, "RWG", 0)
    snc = bempp.function_space(grid, "SNC", 0)
    A = bempp.operators.boundary.maxwell.electric_field(rwg, rwg, snc, k).weak_form().to_dense()
    rhs = bempp.GridFunction(rwg, fun=trace_fun, dual_space=snc)
    return rwg, bempp.GridFunction(rwg, coefficients=scipy.linalg.solve(A, rhs.projections(snc)))


def plane_wave_backscatter(grid, f: float, pol_enu=(1.0, 0.0, 0.0), eps_host: float = 1.0) -> complex:
    """Backscatter far-field amplitude F [m] (sigma = 4 pi |F|^2) of a unit plane wave going down, along pol."""
    bempp = _bempp()
    k = 2 * math.pi * f * math.sqrt(eps_host) / C0
    px, py = float(pol_enu[0]), float(pol_enu[1])

    @bempp.complex_callable
    def trace(x, n, domain_index, result):
        e = np.exp(-1j * k * x[2])
        _tangential_trace(px * e, py * e, 0.0 * e, n, result)

    rwg, sol = _solve(grid, k, trace)
    ff = bempp.operators.far_field.maxwell.electric_field(rwg, np.array([[0.0], [0.0], [1.0]]), k)
    F = -(ff * sol)[:, 0]
    return complex(np.conj(px * F[0] + py * F[1]))


def dipole_scattered_field(grid, f: float, tx_enu, rx_enu, pol_enu=(1.0, 0.0, 0.0), eps_host: float = 1.0,
                           dipole_length: float = 1.0) -> complex:
    """Scattered E [V/m] along pol at rx_enu for a Hertzian dipole (moment dipole_length x 1 A) at tx_enu."""
    bempp = _bempp()
    k = 2 * math.pi * f * math.sqrt(eps_host) / C0
    w = 2 * math.pi * f
    sx, sy, sz = (float(v) for v in tx_enu)
    p = np.asarray(pol_enu, float) / np.linalg.norm(pol_enu)
    px, py, pz = (float(v) for v in p)
    amp = 1j * w * MU0 * dipole_length / (4 * math.pi)

    @bempp.complex_callable
    def trace(x, n, domain_index, result):
        rx_, ry_, rz_ = x[0] - sx, x[1] - sy, x[2] - sz
        R = math.sqrt(rx_ * rx_ + ry_ * ry_ + rz_ * rz_)
        ux, uy, uz = rx_ / R, ry_ / R, rz_ / R
        kR = k * R
        e = amp * np.exp(1j * kR) / R
        a = 1.0 + 1j / kR - 1.0 / (kR * kR)  # exp(-i w t) dipole field: a p - b (p.u) u
        b = 1.0 + 3j / kR - 3.0 / (kR * kR)
        pu = px * ux + py * uy + pz * uz
        _tangential_trace(e * (a * px - b * pu * ux), e * (a * py - b * pu * uy), e * (a * pz - b * pu * uz), n, result)

    rwg, sol = _solve(grid, k, trace)
    pot = bempp.operators.potential.maxwell.electric_field(rwg, np.asarray(rx_enu, float)[:, None], k)
    Es = -(pot * sol)[:, 0]
    return complex(np.conj(px * Es[0] + py * Es[1] + pz * Es[2]))
