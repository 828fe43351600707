"""Refactors change no bit: every case of tests/golden/cases.py reproduces the sha256 of each
logged signal recorded in tests/golden/golden.json (recorded at the commit named there, the
last one before the open-core redesign of issue 9)."""

from __future__ import annotations

import hashlib
import json
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "golden"))
from cases import cases, fingerprint, run  # noqa: E402

GOLDEN = json.loads((Path(__file__).parent / "golden" / "golden.json").read_text())["cases"]
CASES = cases()


def test_every_recorded_case_is_still_a_case():
    """(Cases added later, e.g. an example written after the recording, are not pinned.)"""
    assert set(GOLDEN) <= set(CASES)


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_bit_identical_to_the_recorded_run(name):
    got = fingerprint(run(CASES[name]))
    want = GOLDEN[name]
    assert got["status"] == want["status"] and got["n"] == want["n"]
    # stats: every recorded counter unchanged; those added later (issue 13: what the fixed
    # step made of the requested duration and log interval; issue 10: the sampled sensor
    # chain's readings held over a flagged transmitter) are the only new keys
    added = {"simulated_duration_s", "log_interval_s", "sensor_readings_held"}
    assert set(got["stats"]) - set(want["stats"]) <= added
    assert {k: got["stats"][k] for k in want["stats"]} == want["stats"]
    # the one change the redesign made on purpose: a block's logged states are signals only of
    # the runs that have that block (theta_hat2..4 were logged, constant at their nominal
    # initial values, for every controller); a dropped column must have been that constant
    nom = CASES[name].plant.params
    const = {f"theta_hat{i}": hashlib.sha256(np.full(want["n"], getattr(nom, f"theta{i}"))
                                             .tobytes()).hexdigest()[:24] for i in (2, 3, 4)}
    dropped = {k for k in set(want["signals"]) - set(got["signals"])
               if k in const and want["signals"][k] == const[k]}
    changed = [k for k in want["signals"]
               if k not in dropped and got["signals"].get(k) != want["signals"][k]]
    assert not changed, f"signals that changed: {changed}"
    assert set(got["signals"]) == set(want["signals"]) - dropped
