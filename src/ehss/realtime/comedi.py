"""The Comedi backend: the paper's boards, PCI-1716 (16-bit A/D, comedi driver adv_pci1710)
and ACL-6126 (12-bit D/A, driver pcl726), through comedilib (``libcomedi.so.0``, Debian
``libcomedi0``) by ctypes.

**Never run on hardware**: it is tested against a fake comedilib that records the calls and
returns codes (``tests/test_rt_comedi.py``). Before a first run on a bench, check the channels,
ranges and reference with ``comedi_test``/``comedi_board_info`` and compare a few codes with a
calibrator.

The ``[rt.comedi]`` table (defaults in brackets)::

    library = "libcomedi.so.0"
    ai_device = "/dev/comedi0"     # the PCI-1716
    ai_subdevice = 0
    ai_channels = [0, 1, 2]        # displacement, chamber pressure p1, chamber pressure p2
    ai_range = 0                   # comedi range index; must be the sensors' adc_range
    ai_aref = "ground"             # ground | common | diff
    ao_device = "/dev/comedi1"     # the ACL-6126
    ao_subdevice = 0
    ao_channel = 0
    ao_range = 0                   # must be the actuator's dac_range
    ao_aref = "ground"

Opening checks each board against the scenario's converter conventions
(:mod:`ehss.plant.signal_chain`): the A/D's maxdata must be 2^adc_bits - 1 and its range the
sensors' ``adc_range``, the D/A's maxdata 2^dac_bits - 1 and its range the actuator's
``dac_range``, so a raw code means on the bench what it means in the simulation. The target
then treats the codes exactly as the simulated bench's (code -> V -> mA -> SI, the NE43 checks
on the current the code stands for); there is no conditioner status line, so over-range above
the A/D's top is seen as a saturated code, not flagged.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from ehss.core import layout as L
from ehss.errors import ConfigError
from ehss.plant.signal_chain import (
    ACTUATOR_DAC_BITS,
    ACTUATOR_DAC_VMAX,
    ACTUATOR_DAC_VMIN,
    SENSOR_ADC_BITS,
    SENSOR_ADC_VMAX,
    SENSOR_ADC_VMIN,
)
from ehss.realtime.links import GOT, MISSED

AREF = {"ground": 0, "common": 1, "diff": 2}
DEFAULTS = {"library": "libcomedi.so.0", "ai_device": "/dev/comedi0", "ai_subdevice": 0,
            "ai_channels": [0, 1, 2], "ai_range": 0, "ai_aref": "ground",
            "ao_device": "/dev/comedi1", "ao_subdevice": 0, "ao_channel": 0, "ao_range": 0,
            "ao_aref": "ground"}


class ComediRange(ctypes.Structure):
    _fields_ = [("min", ctypes.c_double), ("max", ctypes.c_double), ("unit", ctypes.c_uint)]


def load_library(name: str):
    """comedilib by ctypes, with the prototypes this backend calls."""
    lib = ctypes.CDLL(name)
    lib.comedi_open.restype = ctypes.c_void_p
    lib.comedi_open.argtypes = [ctypes.c_char_p]
    lib.comedi_close.argtypes = [ctypes.c_void_p]
    lib.comedi_get_maxdata.restype = ctypes.c_uint
    lib.comedi_get_maxdata.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint]
    lib.comedi_get_range.restype = ctypes.POINTER(ComediRange)
    lib.comedi_get_range.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint,
                                     ctypes.c_uint]
    lib.comedi_data_read.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint,
                                     ctypes.c_uint, ctypes.c_uint, ctypes.POINTER(ctypes.c_uint)]
    lib.comedi_data_write.argtypes = [ctypes.c_void_p, ctypes.c_uint, ctypes.c_uint,
                                      ctypes.c_uint, ctypes.c_uint, ctypes.c_uint]
    return lib


def _settings(table) -> dict:
    d = dict(DEFAULTS)
    table = dict(table or {})
    unknown = set(table) - set(DEFAULTS)
    if unknown:
        raise ConfigError(f"scenario.rt.comedi.{sorted(unknown)[0]}: unknown field; valid "
                          f"fields: {', '.join(sorted(DEFAULTS))}", path="rt.comedi")
    d.update(table)
    for key in ("ai_aref", "ao_aref"):
        if d[key] not in AREF:
            raise ConfigError(f"scenario.rt.comedi.{key} must be ground, common or diff, got "
                              f"{d[key]!r}", path=f"rt.comedi.{key}")
    ch = d["ai_channels"]
    if not (isinstance(ch, list) and len(ch) == 3 and all(isinstance(c, int) and c >= 0
                                                          for c in ch)):
        raise ConfigError("scenario.rt.comedi.ai_channels must be three channel numbers "
                          "(displacement, p1, p2)", path="rt.comedi.ai_channels")
    return d


class ComediBackend:
    """The boards as a target backend (see the module docstring)."""

    simulated = False

    def __init__(self, scenario, table=None, lib=None):
        cfg = _settings(table)
        self.cfg = cfg
        self.lib = lib if lib is not None else load_library(cfg["library"])
        P, I, _, _ = scenario.pack()
        if int(I[L.I_SENSORS]) != 1 or int(I[L.I_ACTUATOR]) != 1:
            raise ConfigError("the comedi backend needs the scenario's [bench] sensor chain "
                              "and D/A (their ranges and bits describe the boards)",
                              path="bench")
        self.ai = self._open(cfg["ai_device"])
        self.ao = self._open(cfg["ao_device"]) if cfg["ao_device"] != cfg["ai_device"] \
            else self.ai
        self._ai_args = [(cfg["ai_subdevice"], c, cfg["ai_range"], AREF[cfg["ai_aref"]])
                         for c in cfg["ai_channels"]]
        self._ao_args = (cfg["ao_subdevice"], cfg["ao_channel"], cfg["ao_range"],
                         AREF[cfg["ao_aref"]])
        for (sub, ch, rng, _), o in zip(self._ai_args, (L.P_SENS_X, L.P_SENS_P1, L.P_SENS_P2),
                                        strict=True):
            self._check(self.ai, sub, ch, rng, P[o + SENSOR_ADC_VMIN], P[o + SENSOR_ADC_VMAX],
                        P[o + SENSOR_ADC_BITS], "A/D")
        a = L.P_ACT
        sub, ch, rng, _ = self._ao_args
        self._check(self.ao, sub, ch, rng, P[a + ACTUATOR_DAC_VMIN], P[a + ACTUATOR_DAC_VMAX],
                    P[a + ACTUATOR_DAC_BITS], "D/A")
        self._data = ctypes.c_uint(0)
        self._ptr = ctypes.pointer(self._data)
        self.codes = np.zeros(3)
        self.status = np.zeros(3, dtype=np.int64)  # no conditioner status line: ok
        self.truth = np.full(3, math.nan)
        self.flags = 0
        self.errors = 0
        self.last_error = ""
        self.rtt_ns = 0
        self.sent = 0

    @classmethod
    def from_settings(cls, scenario, settings):
        return cls(scenario, getattr(settings, "comedi", None))

    def _open(self, path: str):
        dev = self.lib.comedi_open(path.encode())
        if not dev:
            raise ConfigError(f"comedi_open({path!r}) failed: no such board or no permission",
                              path="rt.comedi")
        return dev

    def _check(self, dev, sub, ch, rng, vmin, vmax, bits, what) -> None:
        top = int(self.lib.comedi_get_maxdata(dev, sub, ch))
        if top != int(2 ** bits) - 1:
            raise ConfigError(f"{what} subdevice {sub} channel {ch}: maxdata {top}, but the "
                              f"scenario's converter has {int(bits)} bits", path="rt.comedi")
        r = self.lib.comedi_get_range(dev, sub, ch, rng)
        if not r:
            raise ConfigError(f"{what} subdevice {sub} channel {ch}: no range {rng}",
                              path="rt.comedi")
        lo, hi = r.contents.min, r.contents.max
        if abs(lo - vmin) > 1e-6 or abs(hi - vmax) > 1e-6:
            raise ConfigError(f"{what} subdevice {sub} channel {ch} range {rng} is "
                              f"[{lo}, {hi}] V, the scenario's is [{vmin}, {vmax}] V",
                              path="rt.comedi")

    def send(self, seq: int, flags: int, u_code: int, u: float, q: float) -> None:
        sub, ch, rng, aref = self._ao_args
        if self.lib.comedi_data_write(self.ao, sub, ch, rng, aref, int(u_code)) < 0:
            self.errors += 1
            self.last_error = "comedi_data_write"
        self.sent += 1

    def poll(self, seq: int, deadline_ns: int) -> int:
        lib, dev, ptr, codes = self.lib, self.ai, self._ptr, self.codes
        for i, (sub, ch, rng, aref) in enumerate(self._ai_args):
            if lib.comedi_data_read(dev, sub, ch, rng, aref, ptr) < 0:
                self.errors += 1
                self.last_error = "comedi_data_read"
                return MISSED
            codes[i] = self._data.value
        return GOT

    def close(self) -> None:
        self.lib.comedi_close(self.ai)
        if self.ao != self.ai:
            self.lib.comedi_close(self.ao)


__all__ = ["ComediBackend", "ComediRange", "load_library"]
