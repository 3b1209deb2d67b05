"""Write ``bench/RESULTS-gpu.md`` on an accelerator: ``clinterp selfcheck`` and the suite.

``python bench/gpu.py [--device D] [--sizes 1e6,1e7] [--out bench/RESULTS-gpu.md]``

Run it on a machine with a GPU OpenCL driver (the project's ``device`` tool lends one to some
sessions): it records the device, the self-check table (every kernel family x layout x dtype
against the reference, with the error against its bound and the points/s), and
``bench/run.py`` on that device (kernel-only and host-to-host end-to-end points/s, fraction of
the measured peak), all in one Markdown file. Exit status 1 if the self-check fails.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--device", default=None, help="device index or name substring")
    p.add_argument("--sizes", default="1e6,1e7")
    p.add_argument("--points", type=int, default=1_000_000, help="points per self-check case")
    p.add_argument("--out", default=str(Path(__file__).with_name("RESULTS-gpu.md")))
    a = p.parse_args(argv)

    import clinterp
    from clinterp import engine, selfcheck

    rt = engine.get_runtime(a.device if a.device is None or not a.device.isdigit()
                            else int(a.device))
    rows = selfcheck.selfcheck(rt, points=a.points)
    table = selfcheck.format_rows(rows, rt.name)
    with tempfile.TemporaryDirectory() as d:
        md = Path(d) / "suite.md"
        cmd = [sys.executable, str(Path(__file__).with_name("run.py")), "--sizes", a.sizes,
               "--markdown", str(md), "-q"]
        if a.device is not None:
            cmd += ["--device", a.device]
        subprocess.run(cmd, check=True)
        suite = md.read_text()
    info = [d for d in clinterp.devices() if d.name.strip() in rt.name]
    text = "\n".join([
        "# clinterp on an accelerator",
        "",
        f"Device: {rt.name} (variant chosen: {rt.variant}); {info[0] if info else ''}",
        "",
        "## Self-check (`clinterp selfcheck`)",
        "",
        "```",
        table,
        "```",
        "",
        "## Benchmark suite (`bench/run.py`)",
        "",
        suite,
    ])
    Path(a.out).write_text(text + "\n")
    print(text)
    return 0 if all(r.ok for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
