"""Rewrite golden.json from the current code (see cases.py)."""

import json
import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from cases import cases, fingerprint, run  # noqa: E402

if __name__ == "__main__":
    # ``record.py``: rewrite every case; ``record.py NAME...``: re-record only the named cases
    # (the rest keep their recording), noting each under "rerecorded" with the commit
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                            cwd=Path(__file__).parent).stdout.strip()
    path = Path(__file__).parent / "golden.json"
    only = sys.argv[1:]
    all_cases = cases()
    if only:
        data = json.loads(path.read_text())
        unknown = sorted(set(only) - set(all_cases))
        if unknown:
            raise SystemExit(f"unknown case(s): {unknown}")
    else:
        data = {"commit": commit, "cases": {}}
    for name, sc in all_cases.items():
        if only and name not in only:
            continue
        data["cases"][name] = fingerprint(run(sc))
        if only:
            data.setdefault("rerecorded", {})[name] = commit
        print(name, data["cases"][name]["status"], data["cases"][name]["n"])
    path.write_text(json.dumps(data, indent=1, sort_keys=True) + "\n")
