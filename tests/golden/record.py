"""Rewrite golden.json from the current code (see cases.py)."""

import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from cases import cases, fingerprint, run  # noqa: E402

if __name__ == "__main__":
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    data = {"commit": commit, "cases": {}}
    for name, sc in cases().items():
        data["cases"][name] = fingerprint(run(sc))
        print(name, data["cases"][name]["status"], data["cases"][name]["n"])
    (Path(__file__).parent / "golden.json").write_text(json.dumps(data, indent=1, sort_keys=True)
                                                      + "\n")
