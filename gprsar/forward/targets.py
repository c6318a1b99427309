"""Scatterers of the buried targets: physical-optics facets for extended targets, GO points for spheres.

Every target is turned into subsurface "items" (a `ScattererSet`) that the synthesis kernel sums:
- Extended targets (disk, standing cylinder, box, lying cylinder) become surface patches: a square grid of
  facets of side `facet_size` (synthesize uses lambda_min_in_air / 4: the two-way delay step
  between adjacent facets is 2 sin(theta_air) facet/c in any medium, so the air criterion applies) over the
  top face, each a small height-field facet with its own position, slope and horizontal area. Each facet radiates with the time-domain
  physical-optics weight Gamma A (n.u) / (2 pi c L_t L_r) times dp/dt (kernels.py), so the sum has the target's
  aperture, footprint and edge response; for a large flat face it converges to the specular GO echo.
- Sign: the top echo uses the normal-incidence Fresnel coefficient from the host soil into the target,
  Gamma = (n_soil - n_target)/(n_soil + n_target): metal -1 (negative, like the surface echo), plastic eps 3 in
  soil eps 4 +0.072 (positive). Dielectric targets add a bottom echo from facets of the bottom face with
  Gamma_bottom = (n_target - n_soil)/(n_target + n_soil) (negative), the two-way transmission 1 - Gamma_top^2
  through the top face, the two-way loss inside the target and an extra delay 2 H (n_target - n_soil) / c for the
  thickness H traversed at the target's speed (vertical-path approximation: refraction at the target's top face
  is neglected). Metal targets have no bottom echo.
- A layered interior (Target.interior: a real mine's pressure plate, air gap and charge, e.g. reduced from
  gprMax's voxel models by gprsar.fdtd.voxel_layers) gives one face per interface, top to bottom: Gamma_k =
  (n_above - n_below) / (n_above + n_below), times the two-way transmissions (1 - Gamma_j^2) of the interfaces
  above, with the delay and loss of the layers above (the homogeneous target is the one-layer case). Primary
  reflections only: no multiples inside the layers.
- Lying cylinders (length > 0, axis along yaw) use the upper half surface as a height field (curved facets);
  their bottom echo uses the lower half. Top-face tilt `tilt_deg` tilts disks and boxes about their long axis
  (yaw direction). The interior of boxes/disks is not meshed (no internal multiples).
- Spheres are one GO point scatterer of amplitude Gamma a/2 (RCS pi a^2), placed at the specular point
  (the kernel shifts it by a along the bisector of the TX and RX rays); no bottom echo for dielectric spheres.
- Facets see the target only from above: no shadowing between targets, no multiple scattering, no creeping
  waves (except through the lying metal cylinders' series correction); the sides of boxes and standing
  cylinders are not meshed.
- Elongated targets carry their axis and the cross-axis response rho for the polarisation factor (antenna.py).
- Lying metal cylinders: their facets also carry the radius and the host index (`pec_cyl_radius`, `n_host`);
  synthesize multiplies their PO echo per frequency by the exact/PO ratio of an infinitely long PEC cylinder
  (cylinder_series.py: eigenfunction series, creeping waves and the resonance region included), TM for the
  polarisation share cos^2(psi) along the axis and TE for sin^2(psi) across it; this replaces rho for them
  (rho = 1 on their facets). Finite length stays physical optics: for pipes shorter than ~2 wavelengths the
  echo along the polarisation (TM) is then up to ~1.3 dB off (8 cm x 20 cm pipe: 1.0-1.3 dB below the exact
  BEM solution in free space at 1-2 GHz, 1.2 dB below gprMax on 2 mm cells in soil; 40 cm long: -1.2 ... +0.4
  dB; gprsar/fdtd/README.md).
The Fresnel coefficient at the target is the normal-incidence value for all facets (an approximation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gprsar.forward.antenna import polarisation_rho
from gprsar.forward.layered_media import attenuation_constant
from gprsar.scene import C0, Scene, Target

KIND_FACET = 0
KIND_POINT = 1


@dataclass
class ScattererSet:
    """Subsurface items (facets and points), all arrays of length M, ENU metres."""

    x: np.ndarray
    y: np.ndarray
    z: np.ndarray  # item height (ENU) [m]
    z_if: np.ndarray  # air-soil interface height above the item [m]
    gx: np.ndarray  # facet slope dz/dx [-] (0 for points)
    gy: np.ndarray  # facet slope dz/dy [-]
    area: np.ndarray  # horizontal facet area [m^2] (0 for points)
    amp: np.ndarray  # reflection amplitude [-] (facets) or Gamma a/2 [m] (points)
    extra_tau: np.ndarray  # extra two-way delay [s]
    extra_loss: np.ndarray  # extra two-way loss [Np]
    kind: np.ndarray  # int8 KIND_FACET / KIND_POINT
    axis_x: np.ndarray  # elongated target axis (unit, horizontal), 0 if none
    axis_y: np.ndarray
    rho: np.ndarray  # cross-axis polarisation response [-] (1 = no polarisation effect)
    spec_radius: np.ndarray  # sphere radius for the specular-point shift [m] (0 = none)
    owner: np.ndarray  # int32 index of the target (-1 for clutter)
    pec_cyl_radius: np.ndarray  # radius [m] of the lying metal cylinder a facet belongs to (0 = none)
    n_host: np.ndarray  # refractive index [-] of the host soil (used with pec_cyl_radius)

    @property
    def size(self) -> int:
        """Number of items M."""
        return int(self.x.size)

    @staticmethod
    def concat(sets: list["ScattererSet"]) -> "ScattererSet":
        """Concatenate several sets."""
        names = ScattererSet.__dataclass_fields__.keys()
        if not sets:
            return empty_set()
        return ScattererSet(**{k: np.concatenate([getattr(s, k) for s in sets]) for k in names})

    def take(self, index: np.ndarray) -> "ScattererSet":
        """The items at `index` (integer indices or boolean mask), as a new set."""
        return ScattererSet(**{k: getattr(self, k)[index] for k in ScattererSet.__dataclass_fields__})


def empty_set() -> ScattererSet:
    """An empty ScattererSet."""
    f = np.zeros(0)
    return ScattererSet(f, f, f, f, f, f, f, f, f, f, np.zeros(0, np.int8), f, f, f, f, np.zeros(0, np.int32), f, f)


def make_set(x, y, z, z_if, amp, *, gx=None, gy=None, area=None, extra_tau=0.0, extra_loss=0.0,
             kind=KIND_FACET, axis=(0.0, 0.0), rho=1.0, spec_radius=0.0, owner=-1, pec_cyl_radius=0.0,
             n_host=1.0) -> ScattererSet:
    """Build a ScattererSet from per-item arrays (scalars are broadcast)."""
    x = np.asarray(x, dtype=np.float64).ravel()
    m = x.size

    def b(v):
        return np.broadcast_to(np.asarray(v, dtype=np.float64), (m,)).astype(np.float64).ravel()

    zero = np.zeros(m)
    return ScattererSet(x, b(y), b(z), b(z_if), zero if gx is None else b(gx), zero if gy is None else b(gy),
                        zero if area is None else b(area), b(amp), b(extra_tau), b(extra_loss),
                        np.full(m, kind, np.int8), b(axis[0]), b(axis[1]), b(rho), b(spec_radius),
                        np.full(m, owner, np.int32), b(pec_cyl_radius), b(n_host))


def host_layer(scene: Scene, depth: float) -> int:
    """Index of the soil layer that contains depth [m] below the surface."""
    top = 0.0
    for i, lay in enumerate(scene.layers[:-1]):
        top += float(lay.thickness or 0.0)
        if depth < top:
            return i
    return len(scene.layers) - 1


def _grid(half_u: float, half_v: float, step: float, step_v: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    nu = max(1, int(math.ceil(2 * half_u / step)))
    nv = max(1, int(math.ceil(2 * half_v / (step if step_v is None else step_v))))
    u = (np.arange(nu) + 0.5) * (2 * half_u / nu) - half_u
    v = (np.arange(nv) + 0.5) * (2 * half_v / nv) - half_v
    uu, vv = np.meshgrid(u, v, indexing="ij")
    return uu.ravel(), vv.ravel()


def target_scatterers(scene: Scene, target: Target, index: int, facet_size: float,
                      f_centre: float) -> ScattererSet:
    """Facets/points of one target (ENU) for a facet side `facet_size` [m] and band centre f_centre [Hz]."""
    if target.depth < 0:
        raise ValueError(f"target {target.label!r}: depth must be >= 0, got {target.depth}")
    if facet_size <= 0:
        raise ValueError("facet_size must be > 0")
    z_if = float(scene.terrain.height(target.x, target.y))
    hl = host_layer(scene, target.depth)
    soil = scene.layers[hl]
    n_s = math.sqrt(soil.eps_r)
    metal = target.material == "metal"
    if not metal and target.eps_r < 1.0:
        raise ValueError(f"target {target.label!r}: eps_r must be >= 1")
    n_t = math.sqrt(target.eps_r)
    g_top = -1.0 if metal else (n_s - n_t) / (n_s + n_t)
    a_s = attenuation_constant(soil.eps_r, soil.sigma, f_centre)
    yaw = math.radians(target.yaw_deg)
    eu = np.array([math.cos(yaw), math.sin(yaw)])  # long axis
    ev = np.array([-math.sin(yaw), math.cos(yaw)])
    lam_c = C0 / (f_centre * n_s)
    shape = target.shape
    z_top = z_if - target.depth

    if shape == "sphere":
        if target.diameter <= 0:
            raise ValueError(f"sphere {target.label!r} needs diameter > 0")
        a = target.diameter / 2
        # GO backscatter of a sphere whose curvature acts inside the soil: Gamma (a/2) / n_host (the 1/n was
        # found missing by the gprMax 3D cross-check, which then agrees to -0.7 dB)
        return make_set([target.x], [target.y], [z_top - a], [z_if], g_top * a / 2 / n_s, kind=KIND_POINT,
                        spec_radius=a, owner=index)

    lying = shape == "cylinder" and target.length > 0
    if shape in ("disk", "cylinder") and not lying:
        if target.diameter <= 0:
            raise ValueError(f"{shape} {target.label!r} needs diameter > 0")
        r = target.diameter / 2
        u, v = _grid(r, r, facet_size)
        keep = u**2 + v**2 <= r**2
        u, v = u[keep], v[keep]
        thick = np.full(u.size, target.height)
        axis, rho = (0.0, 0.0), 1.0
        slope_v = math.tan(math.radians(target.tilt_deg))
        dz_top = slope_v * v
        gv_top = np.full(u.size, slope_v)
        dz_bot, gv_bot = dz_top - thick, gv_top
    elif shape == "box":
        if target.length <= 0 or target.width <= 0:
            raise ValueError(f"box {target.label!r} needs length > 0 and width > 0")
        u, v = _grid(target.length / 2, target.width / 2, facet_size)
        thick = np.full(u.size, target.height)
        long_w = min(target.length, target.width)
        axis = tuple(eu) if target.length >= target.width else tuple(ev)
        rho = polarisation_rho(long_w, lam_c)
        slope_v = math.tan(math.radians(target.tilt_deg))
        dz_top = slope_v * v
        gv_top = np.full(u.size, slope_v)
        dz_bot, gv_bot = dz_top - thick, gv_top
    elif lying:
        if target.diameter <= 0:
            raise ValueError(f"cylinder {target.label!r} needs diameter > 0")
        R = target.diameter / 2
        # across the curvature the facets must resolve the specular point: the FDTD cross-check showed that
        # lambda/4 facets (3-4 across a small pipe) put the apex ~0.07 ns late; R/8 brings it to ~0.03 ns
        facet_v = min(facet_size, R / 8)
        u, v = _grid(target.length / 2, R * 0.98, facet_size, facet_v)
        w = np.sqrt(R**2 - v**2)
        dz_top = -(R - w)
        gv_top = -v / w
        thick = 2 * w
        dz_bot = dz_top - thick
        gv_bot = v / w
        # a metal one has the exact eigenfunction series (cylinder_series.py): synthesize replaces its PO echo by
        # the exact one per frequency and per polarisation (TM along the axis, TE across), so its PO facets carry
        # no cross-axis reduction (PO backscatter is polarisation independent)
        axis, rho = tuple(eu), 1.0 if metal else polarisation_rho(target.diameter, lam_c)
    else:
        raise ValueError(f"unknown target shape {shape!r}")

    # horizontal facet area: the grid cell of _grid
    if shape == "box":
        nu = max(1, int(math.ceil(target.length / facet_size)))
        nv = max(1, int(math.ceil(target.width / facet_size)))
        du = (target.length / nu) * (target.width / nv)
    elif lying:
        nu = max(1, int(math.ceil(target.length / facet_size)))
        nv = max(1, int(math.ceil(2 * R * 0.98 / facet_v)))
        du = (target.length / nu) * (2 * R * 0.98 / nv)
    else:
        n1 = max(1, int(math.ceil(target.diameter / facet_size)))
        du = (target.diameter / n1) ** 2

    def to_enu(uu, vv, dz, gv):
        x = target.x + uu * eu[0] + vv * ev[0]
        y = target.y + uu * eu[1] + vv * ev[1]
        return x, y, z_top + dz, gv * ev[0], gv * ev[1]

    x, y, z, gx, gy = to_enu(u, v, dz_top, gv_top)
    if metal:
        return make_set(x, y, z, z_if, g_top, gx=gx, gy=gy, area=du, axis=axis, rho=rho, owner=index,
                        pec_cyl_radius=R if lying else 0.0, n_host=n_s)
    if target.interior and lying:
        raise ValueError(f"target {target.label!r}: a layered interior needs a disk, box or standing cylinder")
    # one face per interface, top to bottom: soil -> layer 1 -> ... -> layer n -> soil (module doc)
    layers = target.interior or ((None, target.eps_r),)  # None: the target's own thickness under each facet
    n_above, depth_in, tau, loss, trans = n_s, np.zeros(u.size), 0.0, 0.0, 1.0
    faces = []
    for k in range(len(layers) + 1):
        n_below = math.sqrt(layers[k][1]) if k < len(layers) else n_s
        g = (n_above - n_below) / (n_above + n_below)
        last = k == len(layers)
        if g != 0.0:
            dz, gv = (dz_bot, gv_bot) if last else (dz_top - depth_in, gv_top)
            xf, yf, zf, gxf, gyf = to_enu(u, v, dz, gv)
            faces.append(make_set(xf, yf, zf, z_if, g * trans, gx=gxf, gy=gyf, area=du, extra_tau=tau,
                                  extra_loss=loss, axis=axis, rho=rho, owner=index, n_host=n_s))
        if last:
            break
        h = thick if layers[k][0] is None else np.full(u.size, layers[k][0])
        a_k = attenuation_constant(layers[k][1], target.sigma, f_centre)
        tau = tau + 2.0 * h * (n_below - n_s) / C0
        loss = loss + 2.0 * h * (a_k - a_s)
        depth_in = depth_in + h
        trans *= 1.0 - g * g
        n_above = n_below
    return ScattererSet.concat(faces) if faces else empty_set()  # a target of the soil's own permittivity


def scene_target_scatterers(scene: Scene, facet_size: float, f_centre: float) -> ScattererSet:
    """Facets/points of every target of the scene."""
    return ScattererSet.concat([target_scatterers(scene, t, i, facet_size, f_centre)
                                for i, t in enumerate(scene.targets)])
