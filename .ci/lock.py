"""Write constraints.txt: the exact versions of the project's whole dependency tree.

``make lock`` runs this with the project's virtualenv. pip's own resolver walks the tree
(``pyproject.toml`` with the ``dev`` and ``synth`` extras, markers for this Python and
platform), constrained to what that virtualenv has installed, so the file pins what the tests
last passed with; a package the venv lacks comes out at the newest version the ranges allow.
``make`` installs with ``pip install -c constraints.txt`` so a fresh machine gets the same tree.
"""

from __future__ import annotations

import json
import platform
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PROJECT = "limbero-console"
EXTRAS = "dev,synth"


def _normalised(name: str) -> str:
    """The PEP 503 form of a project name (``Jinja2`` and ``jinja2`` are one project)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def _installed(python: str) -> str:
    """``name==version`` lines of everything in the venv except the project itself."""
    out = subprocess.run([python, "-m", "pip", "freeze", "--exclude-editable"],
                         check=True, capture_output=True, text=True).stdout
    return "\n".join(line for line in out.splitlines()
                     if "==" in line and not line.lower().startswith(PROJECT))


def _resolved(python: str, installed: str) -> list[tuple[str, str]]:
    with tempfile.TemporaryDirectory() as tmp:
        current = Path(tmp) / "installed.txt"
        current.write_text(installed + "\n")
        report = Path(tmp) / "report.json"
        subprocess.run(
            [python, "-m", "pip", "install", "--dry-run", "--ignore-installed", "--quiet",
             "--report", str(report), "-c", str(current), f"{ROOT}[{EXTRAS}]"],
            check=True,
        )
        items = json.loads(report.read_text())["install"]
    pins = {(_normalised(item["metadata"]["name"]), item["metadata"]["version"]) for item in items}
    return sorted(pin for pin in pins if pin[0] != PROJECT)


def main() -> int:
    python = sys.argv[1] if len(sys.argv) > 1 else sys.executable
    pins = _resolved(python, _installed(python))
    header = (
        "# The project's whole dependency tree, exact:"
        " `pip install -c constraints.txt -e '.[dev,synth]'`.\n"
        f"# Written by `make lock` (.ci/lock.py) for CPython {platform.python_version()}"
        f" on {platform.system()} {platform.machine()}; edit pyproject.toml, not this file.\n"
    )
    (ROOT / "constraints.txt").write_text(header + "".join(f"{n}=={v}\n" for n, v in pins))
    print(f"constraints.txt: {len(pins)} packages")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
