"""Side-by-side timings of choreo and the tools users would otherwise use, on the same files, in
one run: librosa (music analysis), bvhio (BVH loading with forward kinematics), an EDGE-style
matplotlib renderer, and fairmotion's motion graph. Prints a table (median of N repeats, ratio =
peer / choreo) and writes peers.json and peers.md to the output folder.

Started by scripts/compare-peers, which sets up the virtual environment; run alone with
  python scripts/peers/compare.py --choreo target/release/choreo --data ../shared/data --out reports/peers
"""

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
import tomllib
from dataclasses import asdict, dataclass, field
from importlib import metadata
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import bvh_numpy  # noqa: E402
import edge_render  # noqa: E402
import librosa_peer  # noqa: E402

AUDIO_EXTENSIONS = (".ogg", ".mp3", ".flac", ".wav", ".m4a", ".aac")
RENDER_SECONDS, RENDER_FPS, RENDER_SIZE = 10.0, 30, (640, 360)
FAIRMOTION_TIMEOUT_S = 900  # about 90 s for one partner pair here


@dataclass
class Row:
    stage: str
    input: str
    choreo_s: float | None
    peer_s: float | None
    peer: str
    notes: list = field(default_factory=list)
    repeats: dict = field(default_factory=dict)  # side -> every timing (s)

    @property
    def ratio(self):
        if self.choreo_s and self.peer_s is not None:
            return self.peer_s / self.choreo_s
        return None


@dataclass
class Context:
    choreo: Path
    repo: Path
    data: Path
    tmp: Path
    repeats: int
    quick: bool
    fairmotion_status: str

    def fresh_dir(self, prefix):
        return Path(tempfile.mkdtemp(prefix=prefix, dir=self.tmp))

    def choreo_run(self, *args, cache_dir=None):
        """Runs choreo with its caches in `cache_dir` (a fresh folder when None); returns stdout."""
        cache = cache_dir or self.fresh_dir("cache-")
        proc = subprocess.run([str(self.choreo), "--cache-dir", str(cache), *map(str, args)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"choreo {' '.join(map(str, args[:2]))} failed: {proc.stderr.strip()[-400:]}")
        return proc.stdout


def timed(run, repeats, prepare=lambda: None):
    """Runs `run(prepare())` `repeats` times, timing only `run`. Returns (median s, all s, last result)."""
    times, result = [], None
    for _ in range(repeats):
        arg = prepare()
        t = time.perf_counter()
        result = run(arg)
        times.append(time.perf_counter() - t)
    return statistics.median(times), times, result


def version(package):
    try:
        return metadata.version(package)
    except metadata.PackageNotFoundError:
        return "not installed"


# --- inputs -----------------------------------------------------------------------------------


def duration_s(path):
    """The track's length from its header (libsndfile: ffprobe rejects one of the Ogg files)."""
    import soundfile

    return soundfile.info(str(path)).duration


def music_tracks(data):
    """Every audio file under data/music, by name."""
    return sorted(p for p in (data / "music").rglob("*") if p.suffix.lower() in AUDIO_EXTENSIONS)


def shortest_tracks(data, n):
    """The `n` shortest tracks (the render, synthesis and quick runs use them, to keep the slow
    peers' work small)."""
    return sorted(music_tracks(data), key=duration_s)[:n]


def motion_folder(data):
    """The first folder under data/motion that holds BVH files."""
    for d in sorted((data / "motion").iterdir()):
        if d.is_dir() and any(d.glob("*.bvh*")):
            return d
    raise FileNotFoundError(f"no BVH folder under {data / 'motion'}")


def manifest_for(folder, repo):
    """The folder's manifest.toml, else configs/datasets/<folder>.toml (the full CMU salsa set
    keeps its manifest there), else None (choreo's defaults)."""
    for candidate in (folder / "manifest.toml", repo / "configs" / "datasets" / f"{folder.name}.toml"):
        if candidate.is_file():
            return candidate
    return None


def partner_groups(folder, manifest):
    """The manifest's partner groups present in the folder, else one group per file."""
    files = sorted(p.name for p in folder.glob("*.bvh*"))
    if manifest is not None:
        groups = [g["files"] for g in tomllib.loads(manifest.read_text()).get("partners", [])]
        groups = [g for g in groups if all(f in files for f in g)]
        if groups:
            return groups
    return [[f] for f in files]


def subset_folder(ctx, folder, manifest, names):
    """A folder of links to `names` with a manifest restricted to their partner groups."""
    dest = ctx.fresh_dir("takes-")
    for n in names:
        (dest / n).symlink_to(folder / n)
    if manifest is not None:
        groups = [g for g in partner_groups(folder, manifest) if all(f in names for f in g)]
        parts = [without_partners(manifest.read_text())] + [f"[[partners]]\nfiles = {json.dumps(g)}" for g in groups]
        (dest / "manifest.toml").write_text("\n\n".join(parts) + "\n")
    return dest


def without_partners(text):
    """The manifest's text less its [[partners]] tables (every other table kept as written)."""
    kept, in_partners = [], False
    for line in text.splitlines():
        header = line.strip()
        if header.startswith("["):
            in_partners = header == "[[partners]]"
        if not in_partners:
            kept.append(line)
    return "\n".join(kept).rstrip()


def plain_bvh(ctx, path):
    """A plain .bvh of `path` (decompressed into the temp folder when it is .bvh.gz)."""
    if path.suffix != ".gz":
        return path
    out = ctx.tmp / "plain" / path.stem
    if not out.exists():
        out.parent.mkdir(exist_ok=True)
        out.write_text(bvh_numpy.read_text(path))
    return out


def dataset_facts(manifest):
    """(frame time s, frames to trim) from the manifest; (None, 0) without one."""
    if manifest is None:
        return None, 0
    d = tomllib.loads(manifest.read_text()).get("dataset", {})
    return d.get("frame_time_s"), d.get("trim_start_frames", 0)


# --- a. music analysis ------------------------------------------------------------------------


def compare_music(ctx):
    tracks = shortest_tracks(ctx.data, 2) if ctx.quick else music_tracks(ctx.data)
    rows = []
    librosa_tag = f"librosa {version('librosa')}"

    # Cold: a fresh process each side, on the first track.
    first = tracks[0]
    first_label = str(first.relative_to(ctx.data / "music"))
    choreo_cold, _, _ = timed(lambda _: ctx.choreo_run("music", "analyze", "--no-cache", "--json", first), 1)
    cached = librosa_peer.numba_cache_files()
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, str(HERE / "librosa_peer.py"), str(first)], check=True, capture_output=True, text=True)
    librosa_cold = time.perf_counter() - t
    inner = json.loads(proc.stdout)
    jit = (f"numba's cache held {cached} librosa functions (compiled code loaded from disk)" if cached
           else "numba's cache was empty: this run compiled librosa's JIT functions (first run in this venv; later runs load them)")
    rows.append(Row("music analysis, cold", first_label, choreo_cold, librosa_cold, librosa_tag, [
        "a fresh process each side, wall time: Python start, `import librosa` "
        f"({inner['import_s']:.2f} s), first analysis with numba JIT ({inner['first_call_s']:.2f} s)",
        jit,
    ]))

    # Warm librosa up in this process: import and one call (numba compiles, or loads its cache).
    t = time.perf_counter()
    librosa_peer.analyze(first)
    rows.append(Row("music analysis, first call in process", first_label, None, time.perf_counter() - t, librosa_tag,
                    ["import + first call (the warm-up); not timed again below"]))

    total_choreo = total_librosa = 0.0
    for track in tracks:
        c_s, c_all, c_out = timed(lambda _: ctx.choreo_run("music", "analyze", "--no-cache", "--json", track), ctx.repeats)
        l_s, l_all, l_out = timed(lambda _: librosa_peer.analyze(track), ctx.repeats)
        ours = json.loads(c_out)
        f = librosa_peer.beat_f_measure(l_out["beats_s"], ours["beats_s"])
        rows.append(Row("music analysis, warm", f"{track.relative_to(ctx.data / 'music')} ({ours['duration_s']:.0f} s)", c_s, l_s, librosa_tag, [
            f"tempo librosa {l_out['tempo_bpm']:.2f} vs choreo {ours['tempo_lag_bpm']:.2f} (lag) / {ours['tempo_bpm']:.2f} (beat grid) BPM; "
            f"beats {len(l_out['beats_s'])} vs {len(ours['beats_s'])}, F-measure {f:.3f} (70 ms)",
        ], {"choreo": c_all, "peer": l_all}))
        total_choreo += c_s
        total_librosa += l_s
    rows.append(Row("music analysis, warm, all tracks", f"{len(tracks)} tracks", total_choreo, total_librosa, librosa_tag,
                    ["sum of the per-track medians; choreo = wall time of `choreo music analyze --no-cache --json` (includes process start)"]))
    return rows


# --- b. BVH loading ---------------------------------------------------------------------------


def bvhio_load_all(paths):
    """bvhio: read each file as a hierarchy, then world positions of every joint in every frame.
    Returns (parse s, FK s, frames, the first file's positions, for the cross-check)."""
    import bvhio

    parse_s = fk_s = 0.0
    frames = 0
    probe = None
    for path in paths:
        t = time.perf_counter()
        root = bvhio.readAsHierarchy(str(path))
        t1 = time.perf_counter()
        layout = root.layout()
        first, last = root.getKeyframeRange()
        out = np.empty((last - first + 1, len(layout), 3))
        for k, f in enumerate(range(first, last + 1)):
            root.loadPose(f)
            for j, (joint, _, _) in enumerate(layout):
                out[k, j] = joint.PositionWorld
        fk_s += time.perf_counter() - t1
        parse_s += t1 - t
        frames += out.shape[0]
        if probe is None:
            probe = out
    return parse_s, fk_s, frames, probe


def compare_bvh(ctx):
    folder = motion_folder(ctx.data)
    manifest = manifest_for(folder, ctx.repo)
    if ctx.quick:
        names = [n for g in partner_groups(folder, manifest)[:2] for n in g]
        build_dir = subset_folder(ctx, folder, manifest, names)
    else:
        names = sorted(p.name for p in folder.glob("*.bvh*"))
        build_dir = folder
    plain = [plain_bvh(ctx, folder / n) for n in names]

    manifest_args = ["--manifest", manifest] if manifest and build_dir == folder else []  # a subset carries its own
    import_fk = []  # choreo's own timer of the parse + FK stage, one per build

    def build(cache):
        summary = json.loads(ctx.choreo_run("db", "build", "--motion", build_dir, *manifest_args, "--out", cache / "db.choreodb", "--json", cache_dir=cache))
        if summary["cache_hit"]:
            raise RuntimeError("choreo db build hit its cache")
        import_fk.append(summary["timings_s"]["import_fk"])
        return summary

    c_s, c_all, summary = timed(build, ctx.repeats, lambda: ctx.fresh_dir("db-"))
    p_s, p_all, (parse_s, fk_s, frames, probe) = timed(lambda _: bvhio_load_all(plain), ctx.repeats)
    check = np.abs(bvh_numpy.forward_kinematics(bvh_numpy.load(plain[0]))[[0, -1]] - probe[[0, -1]]).max()

    label = f"{len(names)} files, {frames} frames ({folder.name})"
    tag = f"bvhio {version('bvhio')}"
    common = (f"bvhio: readAsHierarchy + loadPose/PositionWorld for all {frames} frames, one core "
              f"(last run: parse {parse_s:.2f} s, FK {fk_s:.2f} s); world positions match an independent numpy FK to {check:.1e} file units")
    gz = ["choreo reads the .bvh.gz files (gunzip included), bvhio the plain files decompressed beforehand (not timed)"] if names[0].endswith(".gz") else []
    return [
        Row("BVH load + FK", label, statistics.median(import_fk), p_s, tag, [
            "choreo: the `import_fk` stage timer of `db build --json` (parse + FK of every file, in parallel on all cores, files already read)",
            *gz,
            common,
        ], {"choreo": import_fk, "peer": p_all}),
        Row("BVH folder -> database", label, c_s, p_s, tag, [
            f"choreo: wall time of `db build` (process start, read, parse, FK, intensity, motion beats, {summary['segments']} four-count segments, "
            "features, writing the database; fresh cache each run). bvhio: load + FK only, as above",
        ], {"choreo": c_all, "peer": p_all}),
    ]


# --- c. rendering -----------------------------------------------------------------------------


def probe_video(path):
    out = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-count_packets", "-show_entries",
                          "stream=width,height,nb_read_packets", "-of", "json", str(path)], capture_output=True, text=True, check=True)
    s = json.loads(out.stdout)["streams"][0]
    return f"{s['nb_read_packets']} frames {s['width']}x{s['height']}"


def compare_render(ctx):
    folder = motion_folder(ctx.data)
    manifest = manifest_for(folder, ctx.repo)
    frame_time, trim = dataset_facts(manifest)
    source = sorted(folder.glob("*.bvh*"))[0]
    bvh = plain_bvh(ctx, source)
    music = shortest_tracks(ctx.data, 1)[0]
    size = f"{RENDER_SIZE[0]}x{RENDER_SIZE[1]}"
    frame_time = frame_time or bvh_numpy.load(bvh).frame_time_s

    def choreo_render(out):
        return ctx.choreo_run("render", bvh, "--music", music, "--out", out, "--frame-time", frame_time, "--trim", trim,
                              "--duration", RENDER_SECONDS, "--size", size, "--fps", RENDER_FPS)

    c_out = ctx.tmp / "choreo.mp4"
    c_s, c_all, log = timed(choreo_render, ctx.repeats, lambda: c_out)
    adapter = log.split(" on ", 1)[1].split(" in ")[0] if " on " in log else "an unknown adapter"
    e_out = ctx.tmp / "edge.mp4"
    e_s, e_all, _ = timed(lambda out: edge_render.render(bvh, music, out, frame_time, trim, RENDER_SECONDS, RENDER_FPS, RENDER_SIZE),
                          ctx.repeats, lambda: e_out)
    return [Row("render 10 s to MP4 with music", f"{source.name}, {size}, {RENDER_FPS} fps", c_s, e_s, f"matplotlib {version('matplotlib')} (EDGE-style)", [
        f"choreo render on {adapter}, default camera (follow) and overlay, x264 via ffmpeg; output {probe_video(c_out)}",
        f"EDGE-style: 3-D axes, floor plane, one line per bone, foot-contact markers, FuncAnimation -> GIF (Pillow) -> ffmpeg MP4 with the music; output {probe_video(e_out)}",
        f"music: {music.name} from 0 s; BVH frame time {frame_time:.6f} s, {trim} frames trimmed",
    ], {"choreo": c_all, "peer": e_all})]


# --- d. motion graph --------------------------------------------------------------------------


def compare_motion_graph(ctx):
    folder = motion_folder(ctx.data)
    manifest = manifest_for(folder, ctx.repo)
    frame_time, _ = dataset_facts(manifest)
    names = partner_groups(folder, manifest)[0]
    music = shortest_tracks(ctx.data, 1)[0]
    tag = f"fairmotion {version('fairmotion')}"
    label = " + ".join(names)
    if ctx.fairmotion_status.startswith("not installed"):
        reason = ctx.fairmotion_status
        return [Row("motion graph build", label, None, None, "fairmotion", [f"did not run: {reason}"]),
                Row("graph search + motion", f"{label}, {music.name}", None, None, "fairmotion", [f"did not run: {reason}"])]

    takes = subset_folder(ctx, folder, manifest, names)

    def build(cache):
        summary = json.loads(ctx.choreo_run("db", "build", "--motion", takes, "--out", cache / "db.choreodb", "--json", cache_dir=cache))
        if summary["cache_hit"]:
            raise RuntimeError("choreo db build hit its cache")
        return summary

    b_s, b_all, summary = timed(build, ctx.repeats, lambda: ctx.fresh_dir("mg-"))
    db = summary["database"]
    music_cache = ctx.fresh_dir("music-")
    ctx.choreo_run("music", "analyze", music, cache_dir=music_cache)  # so synth reads the analysis from its cache
    s_s, s_all, synth = timed(lambda _: json.loads(ctx.choreo_run("synth", "--db", db, "--music", music, "--json", cache_dir=music_cache)), ctx.repeats)

    fps = 1.0 / (frame_time or bvh_numpy.load(plain_bvh(ctx, folder / names[0])).frame_time_s)
    cmd = [sys.executable, str(HERE / "fairmotion_peer.py"), "--fps", str(fps), "--length", f"{synth['duration_s']:.3f}",
           "--workers", str(os.cpu_count()), *[str(plain_bvh(ctx, folder / n)) for n in names]]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=FAIRMOTION_TIMEOUT_S)
        reason = None if proc.returncode == 0 else (proc.stderr.strip().splitlines() or ["no output"])[-1]
    except subprocess.TimeoutExpired:
        reason = f"stopped after {FAIRMOTION_TIMEOUT_S} s"
    if reason:
        return [Row("motion graph build", label, b_s, None, tag, [f"did not run: {reason}"]),
                Row("graph search + motion", f"{label}, {music.name}", s_s, None, tag, [f"did not run: {reason}"])]
    fm = json.loads(proc.stdout.strip().splitlines()[-1])
    t = fm["timings_s"]
    install = (f"fairmotion {ctx.fairmotion_status}; the 0.0.4 typo `Joint.child_joint` aliased to `child_joints` (the graph crashes without it); "
               "one run (minutes per run), timed by phase inside the process")
    return [
        Row("motion graph build", label, b_s, t["load"] + t["velocity"] + t["construct"], tag, [
            f"choreo: wall time of `db build` on these takes ({summary['segments']} segments, S_seg between all of them); fresh cache each run",
            f"fairmotion: BVH load {t['load']:.1f} s + velocities {t['velocity']:.1f} s + graph {t['construct']:.1f} s "
            f"({fm['nodes']} nodes of 1.5 s, {fm['edges']} edges, {fm['nodes_kept']} kept by SCC; {os.cpu_count()} worker processes); frame rate set to {fps:.0f} fps",
            install,
        ], {"choreo": b_all, "peer": [t["load"] + t["velocity"] + t["construct"]]}),
        Row("graph search + motion", f"{label}, {music.name} ({synth['duration_s']:.0f} s)", s_s, t["walk"], tag, [
            f"choreo: wall time of `synth --json` (Dijkstra over {synth['bars']} bars, time warp, blends, evaluation; music analysis read from cache)",
            f"fairmotion: create_random_motion (visit-weighted random walk with 0.5 s blends) for {fm['motion_s']:.1f} s, no music",
        ], {"choreo": s_all, "peer": [t["walk"]]}),
    ]


# --- report -----------------------------------------------------------------------------------


def fmt(v, digits=3):
    return "-" if v is None else f"{v:.{digits}f}"


def table_lines(rows, markdown):
    head = ["stage", "input", "choreo s", "peer s", "ratio", "peer", "notes"]
    body = [[r.stage, r.input, fmt(r.choreo_s), fmt(r.peer_s), "-" if r.ratio is None else f"{r.ratio:.1f}x", r.peer, f"[{i + 1}]"]
            for i, r in enumerate(rows)]
    if markdown:
        return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(b) + " |" for b in body]
    widths = [max(len(x[c]) for x in [head] + body) for c in range(len(head))]
    return ["  ".join(x[c].ljust(widths[c]) for c in range(len(head))) for x in [head] + body]


def notes_lines(rows):
    return [f"[{i + 1}] " + "; ".join(r.notes) for i, r in enumerate(rows)]


def write_atomic(path, text):
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def environment(ctx):
    version_line = subprocess.run([str(ctx.choreo), "--version"], capture_output=True, text=True).stdout.strip()
    return {
        "date": time.strftime("%Y-%m-%d %H:%M:%S %z"),
        "choreo": f"{version_line} ({ctx.choreo})",
        "python": platform.python_version(),
        "packages": {p: version(p) for p in ("librosa", "numba", "numpy", "scipy", "bvhio", "matplotlib", "fairmotion", "networkx")},
        "cpus": os.cpu_count(),
        "load_average": os.getloadavg(),
        "machine": platform.platform(),
        "data": str(ctx.data),
        "mode": "quick" if ctx.quick else "full",
        "repeats": ctx.repeats,
        "fairmotion_install": ctx.fairmotion_status,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--choreo", type=Path, required=True, help="the choreo binary")
    ap.add_argument("--data", type=Path, required=True, help="data folder with motion/ and music/")
    ap.add_argument("--out", type=Path, required=True, help="where peers.json and peers.md go")
    ap.add_argument("--quick", action="store_true", help="fewer files and one repeat")
    ap.add_argument("--repeats", type=int, help="repeats per timing (default 3, quick 1)")
    ap.add_argument("--fairmotion-status", default="not installed: not set up (run scripts/compare-peers)",
                    help="how fairmotion was installed, from scripts/compare-peers")
    args = ap.parse_args()

    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="choreo-peers-") as tmp:
        ctx = Context(args.choreo.resolve(), HERE.parent.parent, args.data.resolve(), Path(tmp),
                      args.repeats or (1 if args.quick else 3), args.quick, args.fairmotion_status)
        env = environment(ctx)
        print(f"choreo vs peers: {env['mode']} mode, median of {ctx.repeats}, data {ctx.data}, {env['cpus']} CPUs, load {env['load_average'][0]:.2f}", flush=True)
        rows = []
        for name, stage in (("music analysis", compare_music), ("BVH loading", compare_bvh), ("rendering", compare_render), ("motion graph", compare_motion_graph)):
            t = time.perf_counter()
            print(f"-- {name} ...", flush=True)
            try:
                rows += stage(ctx)
            except Exception as e:  # one failed comparison must not hide the others
                rows.append(Row(name, "-", None, None, "-", [f"did not run: {type(e).__name__}: {e}"]))
            print(f"   {time.perf_counter() - t:.1f} s", flush=True)

    env["load_average_end"] = os.getloadavg()
    text = table_lines(rows, markdown=False) + [""] + notes_lines(rows)
    print("\n" + "\n".join(text))
    report = {"environment": env, "rows": [dict(asdict(r), ratio=r.ratio) for r in rows]}
    write_atomic(args.out / "peers.json", json.dumps(report, indent=2, default=str) + "\n")
    md = ["# choreo vs peers", "",
          f"{env['date']}; {env['choreo']}; {env['mode']} mode, median of {ctx.repeats} (fairmotion: one run); "
          f"{env['cpus']} CPUs, load average {env['load_average'][0]:.2f} at start, {env['load_average_end'][0]:.2f} at the end; data `{env['data']}`.", "",
          "Ratio = peer seconds / choreo seconds (above 1: choreo is faster). Generated by `scripts/compare-peers`.", ""]
    md += table_lines(rows, markdown=True) + [""] + [f"{line}  " for line in notes_lines(rows)] + ["", "Packages: " + ", ".join(f"{k} {v}" for k, v in env["packages"].items())]
    write_atomic(args.out / "peers.md", "\n".join(md) + "\n")
    print(f"\nwrote {args.out / 'peers.json'} and {args.out / 'peers.md'}")


if __name__ == "__main__":
    main()
