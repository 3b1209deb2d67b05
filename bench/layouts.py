"""The default kernel layout against every forced lane width (and an older checkout).

``python bench/layouts.py [--sizes 1e7] [--rounds 3] [--baseline DIR] [--markdown FILE]``

Runs the suite of ``bench/run.py`` (kernel time only: no numpy reference, no external baselines,
no probe) once per configuration: the default layout (the device's native width, or a tuning
file with ``--tuned``), ``CLINTERP_LANES`` = 1, 2, 4, 8 and 16, and, with ``--baseline DIR``, the
``bench/run.py`` of another checkout (e.g. a ``git worktree`` of an older commit) -- each in a
process of its own, the configurations interleaved round by round so that the machine's drift
spreads over all of them. Reports the median kernel throughput over the rounds per case, dtype
and size, the best forced width, and the ratios default / best forced and default / baseline. A
forced width that gives the default's own layout (the native width, or any width for a family
without lanes) is the same configuration: its rounds are pooled with the default's, and the
best forced is the fastest *other* layout (the maximum of several equal noisy figures would
otherwise beat any one of them).
A configuration that crashes or fails is reported with its exit status.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
WIDTHS = (1, 2, 4, 8, 16)
#: the kernel family of each bench case (bench/cases.py), and whether its launcher asks for the
#: streaming layout (clinterp.engine.Runtime.layout)
CASE_FAMILY = {"bspline3": ("bspline", False), "bezier5": ("bezier", True),
               "bezier15": ("bezier", False), "tensor5": ("tensor_bernstein", False),
               "trilinear": ("grid", False)}


def _run(run_py: Path, env: dict[str, str], args: list[str]) -> tuple[int, dict, str]:
    """One run of a run.py; returns (exit status, {(case, dtype, n): kernel M points/s}, tail)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "r.jsonl"
        proc = subprocess.run([sys.executable, str(run_py), *args, "--json", str(out), "-q"],
                              env=env, capture_output=True, text=True, stdin=subprocess.DEVNULL,
                              cwd=run_py.parent.parent)
        rates: dict[tuple[str, str, int], float] = {}
        if out.exists():
            for line in out.read_text().splitlines():
                d = json.loads(line)
                if d.get("type") == "result" and d.get("status") == "ok":
                    rates[(d["case"], d["dtype"], int(d["n"]))] = d["kernel_pts_s"] / 1e6
        return proc.returncode, rates, (proc.stdout + proc.stderr)[-400:]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--cases", default=None, help="run.py --cases (default: all)")
    p.add_argument("--sizes", default="1e7", help="run.py --sizes (default 1e7)")
    p.add_argument("--dtypes", default="float32,float64")
    p.add_argument("--repeat", type=int, default=5, help="run.py --repeat (default 5)")
    p.add_argument("--rounds", type=int, default=3, help="interleaved rounds (default 3)")
    p.add_argument("--baseline", type=Path, default=None,
                   help="another checkout whose bench/run.py is the baseline")
    p.add_argument("--tuned", action="store_true",
                   help="the default configuration uses the tuning file (else CLINTERP_TUNING=0)")
    p.add_argument("--markdown", type=Path, default=None, help="also write the table here")
    args = p.parse_args(argv)

    common = ["--no-numpy", "--no-baselines", "--no-probe", "--sizes", args.sizes,
              "--dtypes", args.dtypes, "--repeat", str(args.repeat)]
    sys.path.insert(0, str(HERE.parent))
    from bench.cases import CASES
    from bench.run import _cpu_flags, _cpu_model

    # one process per case, so that a configuration that crashes loses that case only
    case_names = args.cases.split(",") if args.cases else list(CASES)
    base_env = {k: v for k, v in os.environ.items()
                if k not in ("CLINTERP_LANES", "CLINTERP_VARIANT")}
    base_env["CLINTERP_TUNING"] = "1" if args.tuned else "0"
    configs: list[tuple[str, Path, dict[str, str]]] = [("default", HERE / "run.py", base_env)]
    for w in WIDTHS:
        configs.append((f"L{w}", HERE / "run.py", {**base_env, "CLINTERP_LANES": str(w)}))
    if args.baseline is not None:
        configs.append(("baseline", args.baseline / "bench" / "run.py",
                        {**base_env, "PYTHONPATH": str(args.baseline)}))
    got: dict[str, list[dict]] = {name: [] for name, _, _ in configs}
    status: dict[str, str] = {}
    for r in range(args.rounds):
        # rotate the order, so that no configuration is always first (or last) in a round
        for name, run_py, env in configs[r % len(configs):] + configs[:r % len(configs)]:
            rates: dict[tuple[str, str, int], float] = {}
            for case in case_names:
                rc, part, tail = _run(run_py, env, [*common, "--cases", case])
                rates.update(part)
                if rc != 0:
                    status[f"{name} {case}"] = f"exit {rc}" + (" (crashed)" if rc < 0 else "")
                    print(tail, file=sys.stderr)
            print(f"round {r + 1}/{args.rounds} {name}: {len(rates)} results",
                  file=sys.stderr, flush=True)
            got[name].append(rates)
    keys = sorted({k for runs in got.values() for rates in runs for k in rates})

    import numpy as np

    from clinterp import engine

    rt = engine.get_runtime()
    if not args.tuned:
        rt._tuned = None

    def same_as_default(w: int, key: tuple) -> bool:
        """Whether CLINTERP_LANES=w runs the default's layout for this case and dtype (then its
        rounds are rounds of the default configuration too)."""
        if key[0] not in CASE_FAMILY:
            return False
        fam, streaming = CASE_FAMILY[key[0]]
        lay = rt.layout(fam, key[1], streaming=streaming)
        return (not engine.FAMILIES[fam].lanes) or (w == lay.lanes and lay.origin == "native")

    def runs(name: str, key: tuple) -> list[float]:
        return [rates[key] for rates in got[name] if key in rates]

    def med(name: str, key: tuple) -> float | None:
        vals = runs(name, key)
        if name == "default":
            for w in WIDTHS:
                if same_as_default(w, key):
                    vals += runs(f"L{w}", key)
        return statistics.median(vals) if vals else None
    head = [f"cpu: {_cpu_model()} ({os.cpu_count()} CPUs; flags: {_cpu_flags()})",
            f"device: {rt.name}, native vector width float {rt.native_lanes[np.dtype('f4')]} "
            f"double {rt.native_lanes[np.dtype('f8')]}",
            f"runs: bench/run.py {' '.join(common)} --cases CASE (one process per case and "
            f"configuration); median of {args.rounds} interleaved rounds "
            "(each the median of --repeat calls); kernel M points/s",
            ""]
    cols = ["case", "dtype", "n", "default", *[f"L{w}" for w in WIDTHS], "best forced",
            "default/best"]
    if args.baseline is not None:
        cols += ["baseline", "default/baseline"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    worst = float("inf")
    for key in keys:
        case, dt, n = key
        d = med("default", key)
        forced = {w: med(f"L{w}", key) for w in WIDTHS}
        # the best other layout (a width that runs the default's layout is the default)
        ok = {w: v for w, v in forced.items() if v is not None and not same_as_default(w, key)}
        bw = max(ok, key=lambda w: ok[w]) if ok else None
        cells = [case, dt, f"{n:.0e}", _f(d)] + [
            ("=" if same_as_default(w, key) else "") + _f(forced[w]) for w in WIDTHS]
        ratio = (d / max(ok[bw], d) if bw is not None else 1.0) if d else None
        if ratio is not None:
            worst = min(worst, ratio)
        cells += [f"L{bw}" if bw else "-", _f(ratio, 2)]
        if args.baseline is not None:
            b = med("baseline", key)
            cells += [_f(b), _f(d / b if (d and b) else None, 2)]
        lines.append("| " + " | ".join(cells) + " |")
    if status:
        lines += ["", "failed configurations: " + "; ".join(f"{k}: {v}" for k, v in
                                                             status.items())]
    lines += ["", "=x: that width is the default's layout (its rounds count as the default's); "
              "best forced: the fastest other layout; default/best = default / max(default, "
              "best forced)", f"lowest default/best forced: {worst:.2f}"]
    text = "\n".join(head + lines)
    print(text)
    if args.markdown is not None:
        args.markdown.write_text("```\n" + "\n".join(head) + "```\n\n" + "\n".join(lines) + "\n")
    return 0


def _f(v: float | None, digits: int = 3) -> str:
    if v is None:
        return "-"
    return f"{v:.{digits}g}" if digits == 3 else f"{v:.{digits}f}"


if __name__ == "__main__":
    sys.exit(main())
