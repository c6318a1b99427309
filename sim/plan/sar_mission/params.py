"""Table I parameters of seed 002 as one dataclass in SI units, read from table1.toml."""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any

TABLE1 = Path(__file__).with_name("table1.toml")
C_LIGHT = 299_792_458.0  # speed of light (m/s)


def db_to_lin(db: float) -> float:
    """Power ratio from dB."""
    return 10.0 ** (db / 10.0)


@dataclass(frozen=True)
class SarParams:
    """The system parameters of seed 002 (Table I); names carry their unit."""

    M: int
    L_m: float
    z_max_m: float
    z_min_m: float
    theta_d_deg: float
    theta_3db_deg: float
    snr_min_db: float
    prf_hz: float
    f_hz: float
    beta_w_inv_m3: float
    tau_p_s: float
    B_r_hz: float
    B_c_hz: float
    gamma_db: float
    q_start_wh: float
    P_prop_w: float
    v_mps: float
    P_sar_max_dbm: float
    P_com_max_dbm: float
    R_sl_bps: float
    slot_duration_s: float | None = None  # None: delta_t = Delta_y / v (eq. 1); README on the paper's figures

    @classmethod
    def load(cls, path: Path = TABLE1, **overrides: Any) -> "SarParams":
        """Parameters from a TOML file (default: Table I), with keyword overrides."""
        data = tomllib.loads(Path(path).read_text())
        names = {f.name for f in fields(cls)}
        unknown = set(data) - names
        if unknown:
            raise ValueError(f"unknown SAR mission parameters: {sorted(unknown)}")
        return replace(cls(**data), **overrides)

    @property
    def delta_y_m(self) -> float:
        """Azimuth length per slot Delta_y = L / M (m); Table I's 0.5 m clashes with M = L / Delta_y (README)."""
        return self.L_m / self.M

    @property
    def theta1(self) -> float:
        """Near-edge look angle theta_1 of eq. 8 (rad)."""
        return math.radians(self.theta_d_deg - self.theta_3db_deg / 2.0)

    @property
    def theta2(self) -> float:
        """Far-edge look angle theta_2 of eq. 9 (rad)."""
        return math.radians(self.theta_d_deg + self.theta_3db_deg / 2.0)

    @property
    def swath_per_m(self) -> float:
        """Swath width per metre of altitude, tan(theta_2) - tan(theta_1) of eq. 12 (m/m)."""
        return math.tan(self.theta2) - math.tan(self.theta1)

    @property
    def omega(self) -> float:
        """Omega of eq. 15 (dimensionless)."""
        c1, c2 = math.cos(self.theta1), math.cos(self.theta2)
        return (c1 - c2) / (c1 * c2)

    @property
    def delta_t_s(self) -> float:
        """Slot duration delta_t (s): Delta_y / v of eq. 1 unless slot_duration_s is set."""
        return self.delta_y_m / self.v_mps if self.slot_duration_s is None else self.slot_duration_s

    @property
    def gamma(self) -> float:
        """Reference channel gain over noise variance (1/W at 1 m, linear)."""
        return db_to_lin(self.gamma_db)

    @property
    def snr_min(self) -> float:
        """Minimum radar SNR (linear)."""
        return db_to_lin(self.snr_min_db)

    @property
    def P_sar_max_w(self) -> float:
        """Maximum radar transmit power (W)."""
        return db_to_lin(self.P_sar_max_dbm) * 1e-3

    @property
    def P_com_max_w(self) -> float:
        """Maximum communication transmit power (W)."""
        return db_to_lin(self.P_com_max_dbm) * 1e-3

    @property
    def q_start_j(self) -> float:
        """Battery energy at the start (J)."""
        return self.q_start_wh * 3600.0

    @property
    def log2_A(self) -> float:
        """log2 of A in eq. 24, with R_sl folded in: (B_r tau_p PRF + R_sl) / B_c (dimensionless)."""
        return (self.B_r_hz * self.tau_p_s * self.prf_hz + self.R_sl_bps) / self.B_c_hz

    @property
    def alpha_per_m(self) -> float:
        """alpha of eq. 24: 2 Omega B_r PRF / (c B_c) (1/m)."""
        return 2.0 * self.omega * self.B_r_hz * self.prf_hz / (C_LIGHT * self.B_c_hz)

    def n_bound(self) -> int:
        """Largest feasible number of sweeps by eq. 42 (Proposition 1)."""
        return int(math.floor((self.q_start_j / (self.delta_t_s * self.P_prop_w) + 1.0) / self.M))
