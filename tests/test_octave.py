"""The ``.mat`` result as MATLAB users load it (issue 14, "MATLAB / Octave"): GNU Octave's
``S = load('run.mat')`` gives one double column vector per signal, ``S.units.<name>`` and the
JSON metadata ``S.ehss_meta``; the names, every value (printed with ``%.17g``, which
round-trips float64) and the units must be the Result's exactly.

CI installs Octave (the Debian package ``octave``) in ``.ci/run``; elsewhere the test is
skipped when ``octave-cli`` is not on the PATH.
"""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from ehss.simulation.result import Result
from ehss.simulation.result_io import meta_json

OCTAVE = shutil.which("octave-cli")
pytestmark = pytest.mark.skipif(
    OCTAVE is None, reason="GNU Octave (octave-cli) is not installed: apt-get install octave"
)

SCRIPT = r"""
S = load('{path}');
f = fieldnames(S);
printf('names=%s\n', strjoin(f', ','));
for k = 1:numel(f)
  v = S.(f{{k}});
  if isnumeric(v)
    printf('signal=%s %s %dx%d\n', f{{k}}, class(v), rows(v), columns(v));
    printf('value=%s', f{{k}}); printf(' %.17g', v); printf('\n');
  end
end
u = fieldnames(S.units);
for k = 1:numel(u)
  printf('unit=%s %s\n', u{{k}}, S.units.(u{{k}}));
end
m = jsondecode(S.ehss_meta);
printf('meta=%s %s %d %.17g %s\n', m.status, m.version, m.samples, m.seed, m.sha256);
printf('kb=%.17g\n', m.config.controller.kb);
"""


def _result() -> Result:
    rng = np.random.default_rng(14)
    t = np.linspace(0.0, 0.02, 21)
    y = 1e-3 * np.sin(2 * np.pi * 50 * t) + 1e-7 * rng.standard_normal(t.size)
    x3 = 2e6 * rng.standard_normal(t.size)
    x3[[2, 3, 4, 5]] = [np.inf, -np.inf, 5e-324, -0.0]
    u = rng.standard_normal(t.size)
    u[7] = np.nan
    return Result(
        signals={"t": t, "y_d": y + 1e-6, "y": y, "x1": y, "x3": x3, "u": u,
                 "Delta_hat1": 50 * np.cos(t)},
        units={"t": "s", "y_d": "m", "y": "m", "x1": "m", "x3": "Pa", "u": "V",
               "Delta_hat1": "m/s^2"},
        config={"controller": {"type": "OCNCS", "kb": 1e-3}}, seed=2**40 + 3,
        version="0.9.1", status="diverged", message="x3 left its limits",
        stats={"steps": 20000},
    )


def test_octave_loads_names_values_and_units(tmp_path):
    r = _result()
    path = r.save(tmp_path / "run.mat")
    # Debian's Octave 7 prints "error: ignoring const execution_exception& while preparing to
    # exit" on stderr at every exit; the exit status still tells an error in the script
    out = subprocess.run(
        [OCTAVE, "--no-gui", "--no-init-file", "--quiet", "--eval",
         SCRIPT.format(path=str(path).replace("'", "''"))],
        capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    got = {}
    for line in lines:
        key, _, rest = line.partition("=")
        got.setdefault(key, []).append(rest)

    assert got["names"] == [",".join([*r.names, "ehss_meta", "units"])]
    assert got["signal"] == [f"{k} double {len(r)}x1" for k in r.names]  # column vectors
    values = {v.split(" ")[0]: v.split(" ")[1:] for v in got["value"]}
    assert list(values) == list(r.names)
    for k in r.names:
        back = np.array([float(x) for x in values[k]])  # 'NaN', 'Inf', '-0' parse too
        assert np.array_equal(back, r[k], equal_nan=True), k
        assert np.array_equal(np.signbit(back), np.signbit(r[k])), k  # -0.0 stays -0.0
    assert got["unit"] == [f"{k} {r.units[k]}" for k in r.names]
    status, version, samples, seed, sha = got["meta"][0].split(" ")
    meta = meta_json(r)
    assert (status, version, int(samples)) == ("diverged", "0.9.1", len(r))
    assert float(seed) == r.seed and sha in meta and len(sha) == 64
    assert float(got["kb"][0]) == r.config["controller"]["kb"]
