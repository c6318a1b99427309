"""The buried scene: terrain, soil layers, rough surface, subsurface clutter and targets (local ENU, SI units).

This module only describes the scene; it holds no physics. The flight twin (`sim`) reads the terrain from it
(what the rangefinder sees), the forward model (`gprsar.forward`) reads everything, and scoring reads the
targets. Frames: local ENU, z up, z = 0 at the nominal soil surface; x across-track, y along-track as in the
seed papers. Depths are positive numbers below the local surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

C0 = 299_792_458.0  # speed of light in vacuum [m/s]
EPS0 = 8.854_187_8128e-12  # vacuum permittivity [F/m]
MU0 = 1.256_637_062_12e-6  # vacuum permeability [H/m]

TerrainKind = Literal["flat", "slope", "bumps", "ruts"]
TargetShape = Literal["disk", "cylinder", "box", "sphere"]
TargetMaterial = Literal["metal", "dielectric"]


def topp_permittivity(water_content: float) -> float:
    """Relative permittivity [-] of a mineral soil from volumetric water content [m3/m3] (Topp et al., 1980)."""
    th = water_content
    return 3.03 + 9.3 * th + 146.0 * th**2 - 76.7 * th**3


@dataclass(frozen=True)
class Terrain:
    """Large-scale ground height z_ground(x, y) [m] (flat, slope, bumps, or ruts of a dirt road).

    The rough-surface micro-relief is separate (`Surface`); the terrain is what the flight twin's rangefinder
    sees and what the forward model uses as the mean air-soil interface.
    """

    kind: TerrainKind = "flat"
    slope_x: float = 0.0  # dz/dx [m/m] (kind = "slope")
    slope_y: float = 0.0  # dz/dy [m/m] (kind = "slope")
    bump_height: float = 0.0  # amplitude of sinusoidal bumps [m] (kind = "bumps")
    bump_wavelength: float = 4.0  # wavelength of the bumps [m] (kind = "bumps")
    rut_depth: float = 0.0  # depth of the two wheel ruts [m] (kind = "ruts")
    rut_width: float = 0.3  # width (2 sigma) of each rut [m]
    rut_centres_x: tuple[float, ...] = ()  # across-track positions of the ruts [m] (run along y)

    def height(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """Ground height z [m] at horizontal ENU positions x, y [m]."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if self.kind == "flat":
            return np.zeros(np.broadcast(x, y).shape)
        if self.kind == "slope":
            return self.slope_x * x + self.slope_y * y
        if self.kind == "bumps":
            k = 2.0 * math.pi / self.bump_wavelength
            return self.bump_height * np.sin(k * x) * np.sin(k * y)
        if self.kind == "ruts":
            z = np.zeros(np.broadcast(x, y).shape)
            s = self.rut_width / 2.0
            for xc in self.rut_centres_x:
                z = z - self.rut_depth * np.exp(-0.5 * ((x - xc) / s) ** 2)
            return z
        raise ValueError(f"unknown terrain kind {self.kind!r}")

    def gradient(self, x: np.ndarray | float, y: np.ndarray | float, h: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
        """Terrain slope (dz/dx, dz/dy) [m/m] by central differences of step h [m]."""
        dzdx = (self.height(np.asarray(x) + h, y) - self.height(np.asarray(x) - h, y)) / (2 * h)
        dzdy = (self.height(x, np.asarray(y) + h) - self.height(x, np.asarray(y) - h)) / (2 * h)
        return dzdx, dzdy


@dataclass(frozen=True)
class SoilLayer:
    """One horizontal soil layer; `thickness` None means the bottom half-space."""

    eps_r: float  # relative permittivity [-]
    sigma: float = 0.0  # conductivity [S/m]
    thickness: float | None = None  # [m]; None = half-space (only the last layer)


@dataclass(frozen=True)
class Surface:
    """Random rough air-soil micro-relief added to the terrain (Gaussian-correlated height field)."""

    rms_height: float = 0.0  # [m]
    correlation_length: float = 0.1  # [m]


@dataclass(frozen=True)
class Clutter:
    """Subsurface clutter: small stones and roots scattered randomly in the top soil."""

    density: float = 0.0  # scatterers per m^3
    size_min: float = 0.01  # smallest scatterer diameter [m]
    size_max: float = 0.05  # largest scatterer diameter [m]
    eps_r_mean: float = 6.0  # mean relative permittivity of the scatterers [-]
    eps_r_std: float = 1.0  # spread of the relative permittivity [-]
    depth_max: float = 0.3  # scatterers lie between the surface and this depth [m]


@dataclass(frozen=True)
class Target:
    """A buried object; (x, y) is the horizontal centre, `depth` the depth of its top below the surface [m].

    Size keys by shape: disk and cylinder use `diameter` and `height` (a cylinder with `length` > 0 lies on its
    side with its axis along `yaw_deg`); box uses `length` (along yaw), `width`, `height`; sphere uses `diameter`.
    """

    label: str
    shape: TargetShape
    x: float  # [m] ENU
    y: float  # [m] ENU
    depth: float  # depth of the top face below the local surface [m], >= 0
    material: TargetMaterial = "metal"
    eps_r: float = 1.0  # relative permittivity for dielectric targets [-]
    sigma: float = 0.0  # conductivity of dielectric targets [S/m]
    diameter: float = 0.0  # [m]
    height: float = 0.0  # vertical thickness [m]
    length: float = 0.0  # [m]
    width: float = 0.0  # [m]
    yaw_deg: float = 0.0  # rotation about z from the +x axis [deg]
    tilt_deg: float = 0.0  # tilt of the top face from horizontal [deg]
    id: str = ""  # short identifier, e.g. "i", "xv"; defaults to the label
    # layered interior of a dielectric disk, box or standing cylinder, top to bottom: (thickness [m], eps_r [-])
    # per layer, thicknesses summing to `height` (e.g. a pressure plate over an air gap over the charge);
    # empty: homogeneous eps_r
    interior: tuple[tuple[float, float], ...] = ()

    def footprint_half_extents(self) -> tuple[float, float]:
        """Half sizes (along x, along y) [m] of the axis-aligned box that holds the target's horizontal footprint."""
        if self.shape in ("disk", "sphere") or (self.shape == "cylinder" and self.length <= 0):
            r = self.diameter / 2.0
            return r, r
        if self.shape == "cylinder":
            a, b = self.length / 2.0, self.diameter / 2.0
        else:
            a, b = self.length / 2.0, self.width / 2.0
        c, s = abs(math.cos(math.radians(self.yaw_deg))), abs(math.sin(math.radians(self.yaw_deg)))
        return a * c + b * s, a * s + b * c

    def vertical_extent(self) -> float:
        """Vertical thickness of the target [m]."""
        if self.shape == "sphere":
            return self.diameter
        if self.shape == "cylinder" and self.length > 0:
            return self.diameter
        return self.height


@dataclass(frozen=True)
class Scene:
    """Everything below the radar: terrain, soil, rough surface, clutter and targets."""

    layers: tuple[SoilLayer, ...] = (SoilLayer(eps_r=4.0, sigma=0.005),)
    terrain: Terrain = field(default_factory=Terrain)
    surface: Surface = field(default_factory=Surface)
    clutter: Clutter = field(default_factory=Clutter)
    targets: tuple[Target, ...] = ()

    @property
    def eps_r_top(self) -> float:
        """Relative permittivity of the top soil layer [-]."""
        return self.layers[0].eps_r

    def layer_interfaces_depth(self) -> np.ndarray:
        """Depths [m] of the interfaces below the surface between consecutive layers."""
        depths, d = [], 0.0
        for layer in self.layers[:-1]:
            d += float(layer.thickness or 0.0)
            depths.append(d)
        return np.asarray(depths)
