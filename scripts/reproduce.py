#!/usr/bin/env python3
"""Reproduces the paper's experiments (Sun, King and Pollard 2021, §4.1, §4.2 and Table 2) and writes
REPRODUCTION.md, our results beside the paper's.

The tasks are A, B and C of the 2-D hand (`rotate2d-a`, `-b`, `-c`: rotate the rod by 18–54°,
36–72° and 72–108°) and the 3-D hand's `rotate3d` (twist the cuboid by 18–36° about the
vertical). Each runs in both pipeline variants, one run directory per task and variant:

    manifam run TASK --out DIR/TASK --seed N                         # the default variant
    manifam run DIR/configs/TASK-paper.toml --out DIR/TASK-paper --seed N
    manifam report DIR/RUN --model-samples S

The config file selects the `paper` variant, Algorithms 1 and 2 as the paper writes them
(`[pipeline] variant = "paper"`). On the 2-D tasks that variant follows the paper's search plan (a
line over m ∈ {3, 5, 7, 9, 11, 13} at k = 7, then over k at the best m, 97% success target), and the
default variant its own plan (docs/method.md); `rotate3d` runs its own defaults in both, which are
the paper's 3-D plan (a line over m ∈ {3, 5} at k = 5, then k = 3 at the best m, 90% target). S is
the number of fresh samples the paper's Figure 3 draws in its model rows: 1,000 in 2-D, 100 in 3-D.
A run directory that already holds a finished run (summary.json) is not run again, so an
interrupted reproduction resumes where it stopped; an interrupted run is continued from its run
store; --force starts every run over. A finished run of another seed or variant (summary.json),
or one made with --quick when this call has none or the other way round (`reproduce.json`, where
this script records the seed, variant and quick of each run it makes), is refused, not reported.

The markdown holds a summary (a row per task and variant), then per task and variant: Table 2 as
ours beside the paper's, rows in the paper's order (a row only one side has shows a dash); the
winners; for the 2-D tasks whether the best model has fewer than 13 dimensions (§5.1); the
successful samples of the initial stages and of the whole run beside the paper's; the wall time
beside the paper's; figures copied from the run's report (the Figure 3 panels, the last column of
the paper's Figure 3 for 3-D, and one filmstrip, downscaled in pure Python when a file exceeds
about 300 KB); then a Discussion section listing the differences found, with a
`<!-- discussion -->` marker for the hand-written analysis.

The paper's squared distances SS are sums over its test set, whose size it does not state, so
absolute values cannot be compared; the tables show SS relative to the best row of each side.

Usage (standard library only, Python ≥ 3.11):

    cargo build --release -p manifam-cli
    python3 scripts/reproduce.py --out runs/reproduction --manifam target/release/manifam

`--tasks a,3d` picks tasks (default a,b,c,3d), `--variant manifam|paper` one variant (default both).
`--quick` passes `--quick` to `manifam run` (a small configuration for smoke tests; its numbers
are not a reproduction).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import zlib
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
PAPER_TABLE = HERE / "paper_table2.json"
# --tasks keys and the tasks they name, in the document's order.
TASKS = {"a": "rotate2d-a", "b": "rotate2d-b", "c": "rotate2d-c", "3d": "rotate3d"}
# Pipeline variants in the document's order: the paper's own algorithm first, beside its table.
VARIANTS = ("paper", "manifam")
DEFAULT_VARIANT = "manifam"
VARIANT_TITLES = {"paper": "`paper` variant", "manifam": "default variant"}
# Stages of step 1 (Algorithm 1, initial sampling) and of building one candidate (m, k).
INITIAL_STAGES = ("stratified", "relaxed")
MODEL_STAGES = ("refine", "variance_search", "validate")
MAX_FIGURE_BYTES = 300_000
# Figure 3 panels show five across the page, so a fifth of its width each: halving costs nothing.
MAX_PANEL_BYTES = 120_000
MARKER = "reproduce.json"  # how this script last ran the directory: seed, variant, quick

# ---------------------------------------------------------------------------------------------
# PNG: decode (8-bit, non-interlaced), 2×2 box downscale, encode. Enough for the report's plots.

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # colour type -> samples per pixel


def _chunks(data: bytes):
    pos = len(PNG_SIGNATURE)
    while pos + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        yield kind, data[pos + 8:pos + 8 + length]
        pos += 12 + length


def read_png(path: Path):
    """(width, height, channels, colour type, rows) of an 8-bit non-interlaced PNG without a
    palette, or None for any other PNG (those are copied as they are)."""
    data = path.read_bytes()
    if not data.startswith(PNG_SIGNATURE):
        return None
    header, idat = None, []
    for kind, body in _chunks(data):
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat.append(body)
    if header is None:
        return None
    width, height, depth, ctype, _, _, interlace = header
    if depth != 8 or interlace != 0 or ctype not in CHANNELS:
        return None
    ch = CHANNELS[ctype]
    raw = zlib.decompress(b"".join(idat))
    stride = width * ch
    rows, prev = [], bytearray(stride)
    for y in range(height):
        start = y * (stride + 1)
        ftype, line = raw[start], bytearray(raw[start + 1:start + 1 + stride])
        if ftype == 1:
            for i in range(ch, stride):
                line[i] = (line[i] + line[i - ch]) & 0xFF
        elif ftype == 2:
            line = bytearray((a + b) & 0xFF for a, b in zip(line, prev))
        elif ftype == 3:
            for i in range(stride):
                left = line[i - ch] if i >= ch else 0
                line[i] = (line[i] + ((left + prev[i]) >> 1)) & 0xFF
        elif ftype == 4:
            for i in range(stride):
                a = line[i - ch] if i >= ch else 0
                b = prev[i]
                c = prev[i - ch] if i >= ch else 0
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
                line[i] = (line[i] + pred) & 0xFF
        elif ftype != 0:
            return None
        rows.append(bytes(line))
        prev = line
    return width, height, ch, ctype, rows


def halve(width: int, height: int, ch: int, rows: list[bytes]):
    """2×2 box average (an odd last row or column is dropped)."""
    w2, h2 = width // 2, height // 2
    out = []
    for y in range(h2):
        r0, r1 = rows[2 * y], rows[2 * y + 1]
        line = bytearray(w2 * ch)
        for x in range(w2):
            i, o = 2 * x * ch, x * ch
            for c in range(ch):
                s = r0[i + c] + r0[i + ch + c] + r1[i + c] + r1[i + ch + c]
                line[o + c] = (s + 2) >> 2
        out.append(bytes(line))
    return w2, h2, out


def write_png(path: Path, width: int, height: int, ctype: int, rows: list[bytes]) -> None:
    def chunk(kind: bytes, body: bytes) -> bytes:
        return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF)

    raw = b"".join(b"\x00" + r for r in rows)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, ctype, 0, 0, 0)
    path.write_bytes(PNG_SIGNATURE + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))


def copy_figure(src: Path, dst: Path, max_bytes: int = MAX_FIGURE_BYTES) -> str:
    """Copies a PNG, halving it until it fits in max_bytes (or is 300 px wide); says what it did."""
    dst.parent.mkdir(parents=True, exist_ok=True)
    size = src.stat().st_size
    if size <= max_bytes:
        shutil.copyfile(src, dst)
        return f"copied, {size / 1000:.0f} KB"
    png = read_png(src)
    if png is None:
        shutil.copyfile(src, dst)
        return f"copied without downscaling (PNG format not handled), {size / 1000:.0f} KB"
    width, height, ch, ctype, rows = png
    w0 = width
    # Halve while too large, down to about 300 px wide (a figure narrower is unreadable).
    while width >= 600:
        width, height, rows = halve(width, height, ch, rows)
        write_png(dst, width, height, ctype, rows)
        if dst.stat().st_size <= max_bytes:
            break
    if width == w0 or dst.stat().st_size >= size:
        shutil.copyfile(src, dst)
        return f"copied without downscaling (too narrow to halve), {size / 1000:.0f} KB"
    return f"{w0} → {width} px wide, {size / 1000:.0f} KB → {dst.stat().st_size / 1000:.0f} KB"


# ---------------------------------------------------------------------------------------------
# Running manifam.


@dataclass
class Options:
    out: Path
    manifam: str
    seed: int
    threads: int | None
    quick: bool
    force: bool
    tasks: list[str]  # task names, in TASKS order
    variants: list[str]  # in VARIANTS order
    markdown: Path
    figures_dir: Path


def parse_args(argv: list[str]) -> Options:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", required=True, type=Path, help="directory of the runs (one sub-directory per task and variant)")
    ap.add_argument("--manifam", default="manifam", help="the manifam binary (default: manifam on PATH)")
    ap.add_argument("--seed", type=int, default=0, help="run seed of every task (default 0)")
    ap.add_argument("--threads", type=int, help="worker threads per run (default: all cores)")
    ap.add_argument("--quick", action="store_true", help="pass --quick to manifam run (smoke test, not a reproduction)")
    ap.add_argument("--force", action="store_true", help="start every run over, even finished ones")
    ap.add_argument("--tasks", default=",".join(TASKS), help=f"comma-separated subset of {','.join(TASKS)} (default all)")
    ap.add_argument("--variant", choices=VARIANTS, help="run this pipeline variant only (default: both, paper and manifam)")
    ap.add_argument("--markdown", type=Path, default=Path("REPRODUCTION.md"), help="markdown file to write (default REPRODUCTION.md)")
    ap.add_argument("--figures-dir", type=Path, default=Path("docs/reproduction"), help="where the figures go (default docs/reproduction)")
    a = ap.parse_args(argv)
    keys = [t.strip().lower() for t in a.tasks.split(",") if t.strip()]
    bad = [t for t in keys if t not in TASKS]
    if bad or not keys:
        ap.error(f"--tasks {a.tasks!r}: give a comma-separated subset of {','.join(TASKS)}")
    if a.seed < 0:
        ap.error("--seed must be a whole number ≥ 0")
    if a.threads is not None and a.threads < 1:
        ap.error("--threads must be at least 1")
    tasks = [name for key, name in TASKS.items() if key in keys]
    variants = [a.variant] if a.variant else list(VARIANTS)
    return Options(a.out, a.manifam, a.seed, a.threads, a.quick, a.force, tasks, variants, a.markdown, a.figures_dir)


def read_json(path: Path):
    with open(path, encoding="utf-8") as f:
        return json.load(f)


def run_name(task: str, variant: str) -> str:
    """The run directory's name under --out (and the stem of its figures' files)."""
    return task if variant == DEFAULT_VARIANT else f"{task}-{variant}"


def run_target(opts: Options, task: str, variant: str) -> str:
    """What `manifam run` gets: the task name, or a config file selecting another variant."""
    if variant == DEFAULT_VARIANT:
        return task
    cfg = opts.out / "configs" / f"{run_name(task, variant)}.toml"
    cfg.parent.mkdir(parents=True, exist_ok=True)
    cfg.write_text(f'[evaluator]\nbuiltin = "{task}"\n[pipeline]\nvariant = "{variant}"\n', encoding="utf-8")
    return str(cfg)


def check_finished_run(opts: Options, run_dir: Path, task: str, variant: str) -> str | None:
    """Why the finished run in run_dir is not the one asked for, or None if it is."""
    summary = read_json(run_dir / "summary.json")
    found = summary.get("config", {}).get("pipeline", {}).get("variant", DEFAULT_VARIANT)
    if summary.get("seed") != opts.seed or found != variant:
        why = f"it holds a finished run with seed {summary.get('seed')} and variant {found}, not seed {opts.seed} and variant {variant}"
        if found in VARIANTS and found != variant:
            why += f" (this script keeps the {found} variant's run of {task} in {run_name(task, found)})"
        return why
    marker = run_dir / MARKER
    if marker.is_file() and bool(read_json(marker).get("quick")) != opts.quick:
        return "it holds a finished run made " + ("with" if not opts.quick else "without") + " --quick"
    return None


def run_task(opts: Options, task: str, variant: str, model_samples: int) -> tuple[Path, str | None]:
    """Runs (or resumes, or skips) one task in one variant and writes its report, with at most
    model_samples fresh samples in Figure 3's model panels. Returns the run directory and an
    error message when the run left no summary."""
    name = run_name(task, variant)
    run_dir = opts.out / name
    summary = run_dir / "summary.json"
    if summary.is_file() and not opts.force:
        why = check_finished_run(opts, run_dir, task, variant)
        if why:
            return run_dir, f"the run directory {name} under --out is not this reproduction's run: {why}; pass --force to replace it, or choose another --out"
        print(f"[reproduce] {name}: finished run found, not run again", file=sys.stderr)
    else:
        cmd = [opts.manifam, "run", run_target(opts, task, variant), "--out", str(run_dir), "--seed", str(opts.seed)]
        if opts.threads:
            cmd += ["--threads", str(opts.threads)]
        if opts.quick:
            cmd.append("--quick")
        if opts.force:
            cmd.append("--force")
        print(f"[reproduce] {' '.join(cmd)}", file=sys.stderr, flush=True)
        status = subprocess.run(cmd, stdout=sys.stderr).returncode
        # `manifam run` fails when no candidate reached the target, yet writes the summary.
        if not summary.is_file():
            return run_dir, f"manifam run {name} exited with status {status} and wrote no summary.json (see the run's run.log; rerunning the script continues it)"
        (run_dir / MARKER).write_text(json.dumps({"seed": opts.seed, "variant": variant, "quick": opts.quick}) + "\n", encoding="utf-8")
    report = run_dir / "report.html"
    if opts.force or not report.is_file() or report.stat().st_mtime < summary.stat().st_mtime:
        cmd = [opts.manifam, "report", str(run_dir), "--model-samples", str(model_samples)]
        print(f"[reproduce] {' '.join(cmd)}", file=sys.stderr, flush=True)
        if subprocess.run(cmd, stdout=sys.stderr).returncode != 0:
            print(f"[reproduce] {name}: manifam report failed; the markdown goes on without its figures", file=sys.stderr)
    return run_dir, None


# ---------------------------------------------------------------------------------------------
# Reading a run.


@dataclass
class Run:
    task: str
    variant: str
    dir: Path
    error: str | None = None
    summary: dict = field(default_factory=dict)
    resumed: bool = False
    figures: list[tuple[str, Path, str]] = field(default_factory=list)  # (caption, file, how copied)

    @property
    def ok(self) -> bool:
        return self.error is None and bool(self.summary)

    def stage(self, name: str) -> dict:
        for s in self.summary.get("stages", []):
            if s.get("stage") == name:
                return s
        return {"stage": name, "evaluations": 0, "successes": 0, "seconds": 0.0}

    def total(self, names, key):
        return sum(self.stage(n)[key] for n in names)

    def initial(self, key):
        """Step 1 of Algorithm 1 alone: stratified and relaxed samples (not the segment test)."""
        return self.total(INITIAL_STAGES, key)

    @property
    def segment(self) -> dict:
        """The default variant's segment test, which groups step 1's successes after it."""
        return self.stage("segment_test")

    @property
    def candidates(self) -> list[dict]:
        return self.summary.get("candidates", [])

    @property
    def best(self) -> dict | None:
        # A run that missed the target names its closest candidate with target_met false.
        if not self.summary.get("target_met", True):
            return None
        return self.summary.get("best")

    def ss_reference(self) -> float | None:
        """SS of the best row: the winner's, else the least SS of any kept candidate."""
        if self.best and self.best.get("squared_distance") is not None:
            return self.best["squared_distance"]
        kept = [c["squared_distance"] for c in self.candidates if c.get("squared_distance") is not None]
        return min(kept) if kept else None


def load_run(task: str, variant: str, run_dir: Path, error: str | None) -> Run:
    run = Run(task, variant, run_dir, error)
    if error is None:
        run.summary = read_json(run_dir / "summary.json")
        log = run_dir / "run.log"
        run.resumed = log.is_file() and "continuing task" in log.read_text(encoding="utf-8", errors="replace")
    return run


def strongest_strategy(run_dir: Path) -> int | None:
    """1-based number of the winner's heaviest Gaussian, as the report numbers strategies."""
    try:
        weights = read_json(run_dir / "model.json")["gmm"]["weights"]
        return max(range(len(weights)), key=lambda i: (weights[i], -i)) + 1
    except (OSError, KeyError, TypeError, ValueError):
        return None


def collect_figures(run: Run, figures_dir: Path) -> None:
    stem = run.dir.name
    # Figures of an earlier run would linger beside the markdown without a link.
    for old in [*figures_dir.glob(f"{stem}-figure3-*.png"), figures_dir / f"{stem}-filmstrip.png"]:
        old.unlink(missing_ok=True)
    assets = run.dir / "report_files"
    if not assets.is_dir():
        return
    titles = ["stratified sampling", "relaxed-Gaussian sampling", "after refinement", "final GMM, r = 1", "after variance reduction"]
    for i, title in enumerate(titles, start=1):
        src = assets / f"figure3-{i}.png"
        if src.is_file():
            dst = figures_dir / f"{stem}-figure3-{i}.png"
            run.figures.append((f"{i} · {title}", dst, copy_figure(src, dst, MAX_PANEL_BYTES)))
    strips = sorted(assets.glob("strategy-*-filmstrip.png"), key=lambda p: int(p.name.split("-")[1]))
    if strips:
        best = strongest_strategy(run.dir)
        chosen = next((p for p in strips if p.name == f"strategy-{best}-filmstrip.png"), strips[0])
        dst = figures_dir / f"{stem}-filmstrip.png"
        n = chosen.name.split("-")[1]
        run.figures.append((f"filmstrip of a successful rollout of strategy {n}", dst, copy_figure(chosen, dst)))

# ---------------------------------------------------------------------------------------------
# Formatting.


def count(n) -> str:
    return "–" if n is None else f"{int(n):,}"


def num(x, digits=1) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def paper_num(x) -> str:
    """A paper value as printed there (the JSON keeps its digits: 4 stays 4, 1.0 stays 1.0)."""
    if x is None:
        return "–"
    return str(x) if isinstance(x, int) else repr(float(x))


def duration(seconds: float | None) -> str:
    if seconds is None:
        return "–"
    if seconds < 120:
        return f"{seconds:.1f} s"
    if seconds < 7200:
        return f"{seconds / 60:.1f} min"
    return f"{seconds / 3600:.2f} h"


def ratio(x, ref) -> float | None:
    return None if x is None or ref is None or ref <= 0 else x / ref


def spearman(xs: list[float], ys: list[float]) -> float | None:
    """Spearman's rank correlation with average ranks for ties; None below three pairs."""
    if len(xs) < 3:
        return None

    def ranks(v):
        order = sorted(range(len(v)), key=lambda i: v[i])
        r = [0.0] * len(v)
        i = 0
        while i < len(order):
            j = i
            while j + 1 < len(order) and v[order[j + 1]] == v[order[i]]:
                j += 1
            for t in range(i, j + 1):
                r[order[t]] = (i + j) / 2 + 1
            i = j + 1
        return r

    rx, ry = ranks(xs), ranks(ys)
    mx, my = sum(rx) / len(rx), sum(ry) / len(ry)
    sxy = sum((a - mx) * (b - my) for a, b in zip(rx, ry))
    sxx = sum((a - mx) ** 2 for a in rx)
    syy = sum((b - my) ** 2 for b in ry)
    return None if sxx == 0 or syy == 0 else sxy / math.sqrt(sxx * syy)


def mk(d: dict | None) -> str:
    return "none" if not d else f"m = {d['m']}, k = {d['k']}"


def rel_link(target: Path, markdown: Path) -> str:
    return Path(os.path.relpath(target.resolve(), markdown.resolve().parent)).as_posix()


@dataclass
class Row:
    m: int
    k: int
    paper: dict | None
    ours: dict | None


def table_rows(paper: dict, run: Run) -> list[Row]:
    """The paper's rows in its order, each with our candidate (m, k) if we built it; then ours
    that the paper lacks, in the order built."""
    ours = {(c["m"], c["k"]): c for c in run.candidates}
    rows = [Row(r["m"], r["k"], r, ours.get((r["m"], r["k"]))) for r in paper["rows"]]
    seen = {(r["m"], r["k"]) for r in paper["rows"]}
    rows += [Row(c["m"], c["k"], None, c) for c in run.candidates if (c["m"], c["k"]) not in seen]
    return rows




# ---------------------------------------------------------------------------------------------
# The markdown.

# What each of the paper's simulations is, for the reader (paper_table2.json holds its numbers).
SIMULATION_INTROS = {
    "2-D": "**2-D** (§4.1): a three-finger soft hand (two fingers driven, one passive) rotates a rod by 18–54° (test A), 36–72° (B) "
    "and 72–108° (C); θ ∈ ℝ¹⁶ are the control points of two cubic Bézier fingertip paths; success target 97%.",
    "3-D": "**3-D** (§4.2): three cylindrical foam fingers on a roof-shaped palm, bent by nine tendons (θ ∈ ℝ⁹, their final shortenings), "
    "twist a long thin cuboid on a platform by 18–36° about an axis within 0.2 of vertical; success target 90% (docs/hand3d.md).",
}
VARIANT_INTROS = {
    "paper": "the **`paper` variant**: Algorithms 1 and 2 as the paper writes them, on the paper's search plan (2-D: a line over "
    "m ∈ {3, 5, 7, 9, 11, 13} at k = 7, then over k at the best m), so that its rows line up with the paper's",
    "manifam": "the **default variant**: manifam's own (docs/method.md says where it departs from the paper and why; on the 2-D tasks it builds "
    "its models at m = d = 16, a line over k, each Gaussian's variance scaled down on its own until the model's samples succeed at the target rate)",
}


def paper_tasks(paper_all: dict) -> dict[str, tuple[dict, dict]]:
    """Task name -> (the paper's simulation, the paper's task) from paper_table2.json."""
    return {t["task"]: (sim, t) for sim in paper_all["simulations"] for t in sim["tasks"]}


def command_line(opts: Options) -> str:
    parts = ["python3 scripts/reproduce.py --out DIR", f"--seed {opts.seed}"]
    if opts.threads:
        parts.append(f"--threads {opts.threads}")
    if opts.quick:
        parts.append("--quick")
    if opts.tasks != list(TASKS.values()):
        parts.append("--tasks " + ",".join(key for key, name in TASKS.items() if name in opts.tasks))
    if opts.variants != list(VARIANTS):
        parts.append(f"--variant {opts.variants[0]}")
    return " ".join(parts)


def run_meta(run: Run) -> dict:
    """Configuration facts of one run, the pipeline's defaults filled in for unset keys."""
    p = run.summary.get("config", {}).get("pipeline", {})
    meta = {k: p.get(k) for k in ("c_succ_rate", "n_initial", "max_initial_evaluations")}
    meta["variant"] = p.get("variant") or run.variant
    meta["distance"] = p.get("distance") or "std"  # the pipeline's default reading of Σ_lost
    # Unset keys mean the pipeline's defaults (PipelineParams::n_initial, k_values and first_k
    # in crates/manifam/src/pipeline/params.rs).
    if meta["n_initial"] is None:
        meta["n_initial"] = 1_000 if meta["variant"] == "paper" else 2_000
    ks = p.get("k_set") or [5, 7, 9, 11]
    meta["k_values"] = ks
    meta["k_first"] = p.get("k_first") or (7 if 7 in ks else ks[(len(ks) - 1) // 2])
    return meta


def who(paper: dict, run: Run) -> str:
    """How the document names one run: "Task A, default variant"."""
    return f"{paper['label']}, {VARIANT_TITLES[run.variant]}"


def comparison_table(paper: dict, run: Run) -> list[str]:
    """Table 2's rows beside this run's candidates."""
    ref_ours = run.ss_reference()
    ref_paper = min(r["ss"] for r in paper["rows"])
    best, pbest = run.best, paper["best"]
    out = [
        f"| m | k | paper r | paper SS | paper SS / best | our r | our SS (test set of {count(run.summary.get('test_set_size'))}) | our SS / best | our success rate | our evaluations |",
        "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for row in table_rows(paper, run):
        p, o = row.paper, row.ours
        cells = [str(row.m), str(row.k)]
        if p:
            cells += [paper_num(p["r"]), paper_num(p["ss"]), num(ratio(p["ss"], ref_paper), 2)]
        else:
            cells += ["–", "–", "–"]
        if o:
            ss = o.get("squared_distance")
            rate = o.get("success_rate")
            note = f" (discarded: {o['discarded']})" if o.get("discarded") else ""
            cells += [num(o["r"], 3), num(ss, 1), num(ratio(ss, ref_ours), 2), (num(100 * rate, 1) + "%" if rate is not None else "–") + note, count(o.get("evaluations"))]
        else:
            cells += ["–", "–", "–", "–", "–"]
        if p is not None and (row.m, row.k) == (pbest["m"], pbest["k"]):
            cells[3] = f"**{cells[3]}**"
        if o is not None and best is not None and (row.m, row.k) == (best["m"], best["k"]):
            cells[6] = f"**{cells[6]}**"
        out.append("| " + " | ".join(cells) + " |")
    return out + ["", "Bold: each side's winner. A dash: a model that side did not build (or, for SS, discarded).", ""]


def winner_lines(sim: dict, paper: dict, run: Run, meta: dict, facts: list[str]) -> list[str]:
    """The two winners and, where the paper asks it (§5.1), whether ours has fewer dimensions
    than the almost full-dimensional model."""
    pbest, best = paper["best"], run.best
    pbest_ss = next(r["ss"] for r in paper["rows"] if (r["m"], r["k"]) == (pbest["m"], pbest["k"]))
    out = [f"- Winner, paper: {mk(pbest)} (SS {paper_num(pbest_ss)})."]
    if best:
        out.append(f"- Winner, ours: {mk(best)}, r = {best['r']:.3f}, success rate {100 * best['success_rate']:.1f}%, SS {num(best.get('squared_distance'))}.")
    else:
        rate_seen = max((c.get("success_rate", 0.0) for c in run.candidates), default=None)
        target = meta.get("c_succ_rate")
        out.append(
            "- Winner, ours: **none**: no candidate reached the target success rate"
            + (f" of {100 * target:.0f}%" if target else "")
            + (f" (the best rate seen was {100 * rate_seen:.1f}%)" if rate_seen is not None else "")
            + ". The table still lists every candidate built."
        )
        facts.append(f"{who(paper, run)}: no candidate of ours reached the target success rate, so there is no winner to compare.")
    full_m = sim.get("full_dim_m")
    if best and full_m:
        paper_full = next((r for r in paper["rows"] if r["m"] == full_m), None)
        if paper_full:
            paper_side = f"paper: yes, m = {pbest['m']}, its SS {ratio(pbest_ss, paper_full['ss']):.2f} of its m = {full_m}, k = {paper_full['k']} model's"
        else:
            paper_side = f"paper: yes, m = {pbest['m']}, though its Table 2 has no m = {full_m} row for this test"
        line = f"- Fewer than {full_m} dimensions ({paper_side}): ours **{'yes' if best['m'] < full_m else 'no'}**, m = {best['m']}"
        full = next((c for c in run.candidates if c["m"] == full_m and c.get("squared_distance") is not None), None)
        if full and full is not best and best.get("squared_distance") is not None:
            line += f", its SS {num(ratio(best['squared_distance'], full['squared_distance']), 2)} of our m = {full_m}, k = {full['k']} model's"
        out.append(line + ".")
    return out + [""]


def samples_tables(paper: dict, run: Run) -> list[str]:
    """Successful samples beside the paper's, then every stage of the run."""
    out = [
        "| successful samples | paper | ours | our evaluations |",
        "|---|---:|---:|---:|",
        f"| initial (stratified + relaxed) | {count(paper['initial_successes'])} | {count(run.initial('successes'))} | {count(run.initial('evaluations'))} |",
    ]
    if run.segment["evaluations"]:
        out.append(f"| segment test (grouping the initial successes) | – | {count(run.segment['successes'])} | {count(run.segment['evaluations'])} |")
    out += [f"| final (whole run) | {count(paper['final_successes'])} | {count(run.summary.get('successes'))} | {count(run.summary.get('evaluations'))} |", ""]
    showcase = run.stage("showcase")["successes"]
    if showcase:
        out += [f"Our final count includes {count(showcase)} successes of the `showcase` stage (samples of the winner at r = 1, drawn for the figures).", ""]
    stages = run.summary.get("stages", [])
    if not stages:
        return out
    if all("evaluator_seconds" in s and "store_seconds" in s for s in stages):
        out += ["| stage | evaluations | successes | wall time | in the simulator | in the run store | the rest (PCA, EM, downsampling, sampling) |",
                "|---|---:|---:|---:|---:|---:|---:|"]
        out += [f"| {s['stage']} | {count(s['evaluations'])} | {count(s['successes'])} | {duration(s['seconds'])} "
                f"| {duration(s['evaluator_seconds'])} | {duration(s['store_seconds'])} "
                f"| {duration(max(0.0, s['seconds'] - s['evaluator_seconds'] - s['store_seconds']))} |" for s in stages]
    else:
        out += ["| stage | evaluations | successes | wall time |", "|---|---:|---:|---:|"]
        out += [f"| {s['stage']} | {count(s['evaluations'])} | {count(s['successes'])} | {duration(s['seconds'])} |" for s in stages]
    return out + [""]


def wall_time_lines(sim: dict, paper: dict, run: Run, facts: list[str]) -> list[str]:
    init_s = run.total(INITIAL_STAGES, "seconds")
    n_cand = len(run.candidates)
    per_model = run.total(MODEL_STAGES, "seconds") / n_cand if n_cand else None
    evals = run.summary.get("evaluations")
    out = [
        "| wall time | paper | ours |",
        "|---|---:|---:|",
        f"| initial sampling | about {paper_num(sim['hours_initial'])} h | {duration(init_s)} |",
        f"| one model (m, k): build, refine, reduce variance | about {paper_num(sim['hours_per_model'])} h | {duration(per_model)} (mean of {n_cand}) |",
        f"| whole run | – | {duration(run.summary.get('seconds'))} |",
        "",
        f"Paper: {sim['machine']}. Ours: {count(run.summary.get('threads'))} threads"
        + (f", {1000 * run.summary['seconds'] / evals:.2f} ms of wall time per evaluation over the run" if evals else "")
        + ".",
        "",
    ]
    stage_sum = sum(st.get("seconds", 0.0) for st in run.summary.get("stages", []))
    if stage_sum > 1.02 * run.summary.get("seconds", 0.0) + 1.0:
        warn = (f"the stage wall times sum to {duration(stage_sum)}, more than the run's {duration(run.summary['seconds'])}: "
                "some stage time is counted twice in summary.json, so the stage times above are upper bounds")
        out += [f"Note: {warn}.", ""]
        facts.append(f"{who(paper, run)}: {warn}.")
    if run.resumed:
        out += ["This run was interrupted and continued; batches replayed from its store take no time, so its wall times understate a run from scratch.", ""]
    return out


def figure_lines(sim: dict, paper: dict, run: Run, opts: Options) -> list[str]:
    if not run.figures:
        return ["No figures: the run's report has none (run `manifam report` on it).", ""]
    name = who(paper, run)
    dims = run.summary.get("slice_dims") or []
    where = (f"θ dimensions {', '.join(map(str, dims))} counted from 0 ({', '.join(str(d + 1) for d in dims)} counted from 1, as the paper counts)"
             if dims else "the task's slice of θ")
    n = sim["figure3_model_samples"]
    out = [
        f"Figures from the run's report (`manifam report DIR --model-samples {n}`): Figure 3 as the {paper['figure3_column']} column of the paper's, "
        f"on {where}, with at most {count(n)} fresh samples of the winner in rows 4 and 5, as the paper draws them:",
        "",
    ]
    panels = [f for f in run.figures if "figure3" in f[1].name]
    if panels:
        out += ["| " + " | ".join(c for c, _, _ in panels) + " |", "|" + "---|" * len(panels)]
        out.append("| " + " | ".join(f"![{name}, Figure 3 row {c}]({rel_link(p, opts.markdown)})" for c, p, _ in panels) + " |")
        out.append("")
    for c, p, _ in (f for f in run.figures if "filmstrip" in f[1].name):
        out += [f"![{name}, {c}]({rel_link(p, opts.markdown)})", "", f"{name}, {c} of the winning family, left to right (the paper's Figure 5).", ""]
    return out


def variant_section(sim: dict, paper: dict, run: Run, opts: Options, facts: list[str]) -> list[str]:
    """One run's part of its task's section: its table beside the paper's, winners, samples,
    wall time and figures."""
    meta = run_meta(run)
    target = meta.get("c_succ_rate")
    out = [
        f"### {who(paper, run)}",
        "",
        f"Run `{run.dir.name}` (under `--out`), pipeline variant `{run.variant}`"
        + (f", target success rate {num(100 * target, 0)}%" if target is not None else "")
        + (f", test set of {count(run.summary.get('test_set_size'))} points, Σ_lost of SS read as `{meta['distance']}`" if run.ok else "")
        + ".",
        "",
    ]
    if not run.ok:
        out += [f"**This task's run failed**: {run.error or 'no summary'}.", ""]
        facts.append(f"{who(paper, run)}: the run failed, so nothing of it can be compared.")
    out += comparison_table(paper, run)
    if not run.ok:
        return out + [f"- Winner, paper: {mk(paper['best'])}; ours: no run to compare.", ""]
    out += winner_lines(sim, paper, run, meta, facts)
    out += samples_tables(paper, run)
    out += wall_time_lines(sim, paper, run, facts)
    out += figure_lines(sim, paper, run, opts)
    task_facts(sim, paper, run, meta, facts)
    return out


def task_section(sim: dict, paper: dict, runs: list[Run], opts: Options, facts: list[str]) -> list[str]:
    lo, hi = paper["rotation_deg"]
    out = [f"## {paper['label']}: `{paper['task']}`, rotation by {lo}–{hi}° (§{sim['section']}, Table 2)", ""]
    for run in runs:
        out += variant_section(sim, paper, run, opts, facts)
    return out


def task_facts(sim: dict, paper: dict, run: Run, meta: dict, facts: list[str]) -> None:
    """Differences between this run and the paper, for the Discussion."""
    name = who(paper, run)
    best, pbest = run.best, paper["best"]
    ours = {(c["m"], c["k"]): c for c in run.candidates}
    if best:
        if (best["m"], best["k"]) == (pbest["m"], pbest["k"]):
            facts.append(f"{name}: the same winner as the paper, {mk(best)}.")
        else:
            kept = sorted((c for c in run.candidates if c.get("squared_distance") is not None), key=lambda c: c["squared_distance"])
            rank = next((i + 1 for i, c in enumerate(kept) if (c["m"], c["k"]) == (pbest["m"], pbest["k"])), None)
            prow = next((r for r in paper["rows"] if (r["m"], r["k"]) == (best["m"], best["k"])), None)
            prank = sorted(r["ss"] for r in paper["rows"]).index(prow["ss"]) + 1 if prow else None
            facts.append(
                f"{name}: our winner is {mk(best)}, the paper's {mk(pbest)}; "
                + (f"the paper's winner ranks {rank} of our {len(kept)} kept models" if rank else "we did not build or keep the paper's winner")
                + (f", ours ranks {prank} of the paper's {len(paper['rows'])}" if prank else ", and the paper has no row for ours")
                + "."
            )
    paper_mk = {(r["m"], r["k"]) for r in paper["rows"]}
    missing = [f"({r['m']}, {r['k']})" for r in paper["rows"] if (r["m"], r["k"]) not in ours]
    extra = [f"({c['m']}, {c['k']})" for c in run.candidates if (c["m"], c["k"]) not in paper_mk]
    if missing or extra:
        paper_k1 = sim["k_first"]
        our_k = sorted({(c["m"], c["k"]) for c in run.candidates if c["k"] != meta["k_first"]})
        paper_k = [(r["m"], r["k"]) for r in paper["rows"] if r["k"] != paper_k1]

        def ksearch(pairs):
            if not pairs:
                return "no search over k"
            ms = sorted({m for m, _ in pairs})
            return f"k ∈ {{{', '.join(str(k) for _, k in pairs)}}} at m = {', '.join(map(str, ms))}"

        facts.append(
            f"{name}: (m, k) only in the paper: {', '.join(missing) or 'none'}; only in ours: {', '.join(extra) or 'none'}. "
            f"Besides the line over m at k = {paper_k1}, the paper's table has {ksearch(paper_k)}; "
            f"ours (line over m at k = {meta['k_first']}) tried {ksearch(our_k)} (K = {{{', '.join(str(k) for k in meta['k_values'])}}})."
        )
    for c in run.candidates:
        if c.get("discarded"):
            facts.append(f"{name}: our (m, k) = ({c['m']}, {c['k']}) was discarded: {c['discarded']}.")
    common = [(r, ours[(r["m"], r["k"])]) for r in paper["rows"] if (r["m"], r["k"]) in ours and ours[(r["m"], r["k"])].get("squared_distance") is not None]
    rho = spearman([r["ss"] for r, _ in common], [o["squared_distance"] for _, o in common])
    if rho is not None:
        facts.append(f"{name}: over the {len(common)} models both sides built, the rank correlation (Spearman) of SS is {rho:.2f}.")
    if common:
        mean_r_p = sum(r["r"] for r, _ in common) / len(common)
        mean_r_o = sum(o["r"] for _, o in common) / len(common)
        facts.append(f"{name}: mean variance scale r over those models: ours {mean_r_o:.3f}, the paper's {mean_r_p:.3f}.")
    init_succ, final_succ = run.initial("successes"), run.summary.get("successes")
    facts.append(
        f"{name}: initial successes ours {count(init_succ)} against the paper's {count(paper['initial_successes'])} "
        f"({num(ratio(init_succ, paper['initial_successes']), 2)}×); our step 1 stops once n_initial = {count(meta['n_initial'])} successes are known "
        f"(or its budget of {count(meta.get('max_initial_evaluations'))} evaluations is spent)."
    )
    facts.append(
        f"{name}: final successes ours {count(final_succ)} against the paper's {count(paper['final_successes'])} "
        f"({num(ratio(final_succ, paper['final_successes']), 2)}×), from {len(run.candidates)} model{'s' if len(run.candidates) != 1 else ''} (the paper's table has {len(paper['rows'])}); "
        f"successes added per model: ours {count(per_model_gain(final_succ, init_succ, len(run.candidates)))}, "
        f"the paper's {count(per_model_gain(paper['final_successes'], paper['initial_successes'], len(paper['rows'])))}."
    )
    init_s = run.total(INITIAL_STAGES, "seconds")
    per_model = run.total(MODEL_STAGES, "seconds") / len(run.candidates) if run.candidates else None
    if per_model is not None:
        facts.append(
            f"{name}: wall time of initial sampling {duration(init_s)} against about {paper_num(sim['hours_initial'])} h "
            f"(the paper's took {num(ratio(sim['hours_initial'] * 3600, init_s), 0)}× as long), per model {duration(per_model)} against about "
            f"{paper_num(sim['hours_per_model'])} h ({num(ratio(sim['hours_per_model'] * 3600, per_model), 0)}× as long); "
            f"the simulators differ (the paper's is {sim['simulator']}), as do the machines ({sim['machine']} against {count(run.summary.get('threads'))} threads here)."
        )


def per_model_gain(final, initial, models):
    return None if final is None or initial is None or not models else round((final - initial) / models)


def summary_table(runs: list[Run], papers: dict[str, tuple[dict, dict]]) -> list[str]:
    out = [
        "| task | variant | paper winner | our winner | ours < 13 dims (2-D, §5.1) | initial successes (paper / ours) | final successes (paper / ours) | our evaluations | our wall time |",
        "|---|---|---|---|---|---:|---:|---:|---:|",
    ]
    for run in runs:
        sim, p = papers[run.task]
        b = run.best
        full_m = sim.get("full_dim_m")
        fewer = ("yes" if b["m"] < full_m else "no") if b and full_m else "–"
        init = run.initial("successes") if run.ok else None
        out.append(
            f"| {p['label']} (`{run.task}`) | {VARIANT_TITLES[run.variant]} | {mk(p['best'])} | {mk(b) if run.ok else 'run failed'} | {fewer} | "
            f"{count(p['initial_successes'])} / {count(init)} | {count(p['final_successes'])} / {count(run.summary.get('successes'))} | "
            f"{count(run.summary.get('evaluations'))} | {duration(run.summary.get('seconds'))} |"
        )
    return out + [""]


def markdown(opts: Options, runs: list[Run], paper_all: dict) -> str:
    papers = paper_tasks(paper_all)
    sims = []  # the simulations the runs belong to, in the document's order
    for run in runs:
        if papers[run.task][0] not in sims:
            sims.append(papers[run.task][0])
    version = next((r.summary.get("manifam_version") for r in runs if r.ok), None)
    facts: list[str] = []
    out = [
        "# Reproducing the paper's experiments",
        "",
        "Sun, King and Pollard (2021), §4 and Table 2, on manifam's simulated hands:",
        "",
        *[f"- {SIMULATION_INTROS[s['name']]}" for s in sims],
        "",
        "Each task runs in " + ("these variants of manifam's pipeline:" if len(opts.variants) > 1 else "one variant of manifam's pipeline:"),
        "",
        *[f"- {VARIANT_INTROS[v]}." for v in opts.variants],
        "",
    ]
    if any(s["name"] == "3-D" for s in sims):
        out += [
            "The 3-D task runs on its own defaults in every variant, which are the paper's 3-D plan: a line over m ∈ {3, 5} at k = 5, "
            "then k = 3 at the best m (docs/hand3d.md, \"Runs\").",
            "",
        ]
    out += [
        "Generated by `" + command_line(opts) + "` (`scripts/reproduce.py`; the paper's numbers are in `scripts/paper_table2.json`).",
        "",
        f"- manifam {version or '–'}, seed {opts.seed}; each run's variant, target and test set are at the head of its section.",
    ]
    if opts.quick:
        out += [
            "- **Quick configuration** (`--quick`): few samples and few candidates, to check the pipeline end to end. "
            "These numbers are not a reproduction of the paper; run the script without `--quick` for that.",
        ]
    out += [
        "",
        "## How to read the comparison",
        "",
        "- **SS** is the squared distance of a model to the test set (§3.5.1): a sum over the test points of their in-model and "
        "out-of-model terms. The paper does not say how large its test set was, so its absolute SS and ours are not comparable; "
        "the columns *SS / best* divide each SS by that side's best row (the least SS; for us the winner's when there is one), "
        "so the shape of the two columns can be compared. Our test-set size is in the header of our SS column. "
        "Σ_lost = diag(σ̄) as the paper prints it (`std`) or diag(σ̄²) (`variance`); see docs/method.md.",
        "- **r** is the variance scale at which a model's samples reach the target success rate (1 = no reduction).",
        "- **Initial successes** are the successes of the stratified and relaxed-Gaussian stages (step 1 of Algorithm 1); "
        "**final successes** are all successes of the run. Wall time per model is the time of the refine, variance-search and "
        "validate stages divided by the number of models.",
        "",
        "## Summary",
        "",
        *summary_table(runs, papers),
    ]
    for task in opts.tasks:
        sim, paper = papers[task]
        out += task_section(sim, paper, [r for r in runs if r.task == task], opts, facts)
    out += ["## Discussion", "", "### Differences found by the script", ""]
    if opts.quick:
        facts.insert(0, "These runs used the quick configuration, so every difference below may come from its small sample counts alone.")
    out += [f"- {f}" for f in facts] or ["- None."]
    out += ["", "### Why they differ", "", "<!-- discussion -->", ""]
    return "\n".join(out)


def main(argv: list[str]) -> int:
    opts = parse_args(argv)
    paper_all = read_json(PAPER_TABLE)
    papers = paper_tasks(paper_all)
    opts.out.mkdir(parents=True, exist_ok=True)
    runs = []
    for task in opts.tasks:
        model_samples = papers[task][0]["figure3_model_samples"]
        for variant in opts.variants:
            name = run_name(task, variant)
            try:
                run_dir, error = run_task(opts, task, variant, model_samples)
            except OSError as e:
                run_dir, error = opts.out / name, f"could not start the manifam binary given by --manifam ({e.strerror})"
            if error:
                print(f"[reproduce] {name}: {error}", file=sys.stderr)
            run = load_run(task, variant, run_dir, error)
            if run.ok:
                collect_figures(run, opts.figures_dir)
            runs.append(run)
    opts.markdown.parent.mkdir(parents=True, exist_ok=True)
    opts.markdown.write_text(markdown(opts, runs, paper_all), encoding="utf-8")
    print(f"[reproduce] wrote {opts.markdown}", file=sys.stderr)
    for run in runs:
        for caption, path, how in run.figures:
            print(f"[reproduce]   {path}: {how}", file=sys.stderr)
    return 0 if all(r.ok for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
