"""The twin's parameter set (PX4 names) and the PARAM protocol values (PX4 bytewise INT32 encoding)."""

from __future__ import annotations

import struct
from dataclasses import dataclass

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9


@dataclass
class Param:
    """One parameter: name (<= 16 chars), value, MAV_PARAM_TYPE (6 INT32 or 9 REAL32)."""

    name: str
    value: float
    type: int = MAV_PARAM_TYPE_REAL32


def default_params(*, cruise_speed: float, takeoff_alt: float, rtl_alt: float, acc_rad: float,
                   land_speed: float, acc_hor: float) -> list[Param]:
    """The parameters a GCS asks of a PX4 multicopter (speeds m/s, heights m, acceleration m/s^2)."""
    i = MAV_PARAM_TYPE_INT32
    return [Param("SYS_AUTOSTART", 4001, i), Param("MAV_SYS_ID", 1, i), Param("MAV_TYPE", 2, i),
            Param("SYS_HITL", 0, i), Param("COM_RC_IN_MODE", 4, i), Param("NAV_DLL_ACT", 0, i),
            Param("COM_DL_LOSS_T", 10, i),
            Param("MIS_TAKEOFF_ALT", takeoff_alt), Param("MPC_XY_CRUISE", cruise_speed),
            Param("MPC_LAND_SPEED", land_speed), Param("RTL_RETURN_ALT", rtl_alt),
            Param("NAV_ACC_RAD", acc_rad), Param("MPC_ACC_HOR", acc_hor), Param("BAT_N_CELLS", 6, i), Param("BAT_CAPACITY", 0.0),
            Param("EKF2_RNG_CTRL", 1, i), Param("MPC_ALT_MODE", 2, i)]


class ParamTable:
    """Ordered parameters with lookup by name or index."""

    def __init__(self, params: list[Param]) -> None:
        self.params = list(params)
        self._index = {p.name: k for k, p in enumerate(self.params)}

    def __len__(self) -> int:
        return len(self.params)

    def find(self, name: str, index: int) -> int | None:
        """Index of the parameter named `name` (or, if name is empty, `index`); None if there is none."""
        name = name.rstrip("\x00")
        if name:
            return self._index.get(name)
        return index if 0 <= index < len(self.params) else None

    def wire_value(self, k: int) -> float:
        """The float sent in PARAM_VALUE: the value, or the INT32's bytes read as a float (PX4 bytewise)."""
        p = self.params[k]
        if p.type == MAV_PARAM_TYPE_INT32:
            return struct.unpack("<f", struct.pack("<i", int(p.value)))[0]
        return float(p.value)

    def set_from_wire(self, k: int, value: float, ptype: int) -> None:
        """Store a PARAM_SET value (INT32 bytewise decoded); the stored type does not change."""
        p = self.params[k]
        if p.type == MAV_PARAM_TYPE_INT32:
            if ptype == MAV_PARAM_TYPE_REAL32:
                p.value = int(round(value))
            else:
                p.value = struct.unpack("<i", struct.pack("<f", value))[0]
        else:
            p.value = float(value)

    def get(self, name: str) -> float:
        """Value of parameter `name`."""
        return self.params[self._index[name]].value

    def set(self, name: str, value: float) -> None:
        """Set parameter `name` (an INT32 one rounded); KeyError for an unknown name."""
        p = self.params[self._index[name]]
        p.value = int(round(value)) if p.type == MAV_PARAM_TYPE_INT32 else float(value)
