"""The mission viewer: one self-contained HTML file per run (``possearch view DIR``).

``possearch run`` records, after every step, the map layers a user reads (``P``, or the
necessity and possibility of presence) quantised to 256 levels, and the estimate flags of
every cell, into ``history.npz``, beside the area's mask and polygon. :func:`write_viewer`
packs that, the trajectories (``steps.csv`` via the history), the true targets and the
OSPA of each step into ``mission.html``: the data travel inside the page (zlib-compressed,
base64; the browser inflates them with its own ``DecompressionStream``), the script is
inline, nothing is fetched from any host, so the file works offline from ``file://``.

The page holds no science: it draws what the run recorded. The map fills the window (on
resize too; cells stay square), with a scale bar, the metres under the pointer (and the
longitude and latitude on a geographic area, interpolated in a lattice the run computed with
the projection), estimates drawn above the targets, and a chart of OSPA and POS against the
step with the shown step marked; arrows step, space plays. Its state is exposed for tests
and scripts as ``window.possearchViewer`` (``ready``, ``step``, ``drawnStep``, ``layer``,
``cellPixels``, ``scaleBar``, ``pointer``, ``chartMarkerX``, ``playing()``, ``setStep(k)``,
``setLayer(name)``).
"""

from __future__ import annotations

import base64
import json
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from possearch.errors import ExperimentError
from possearch.files import (
    HISTORY_BYTES,
    InputFileError,
    atomic_write_text,
    check_nesting,
    refuse_overwrite,
    regular_size,
    same_file,
    starts_with,
)
from possearch.records import presence_layers
from possearch.world.build import world
from possearch.writers import register_writer, writers

LEVELS = 255  # a layer value v is stored as round(255 v)
#: the most bytes of layers a history keeps; a longer or larger mission keeps every s-th step
BUDGET = 64 * 2**20


class MissionHistory:
    """The layers and estimates of one mission's steps, as the viewer draws them.

    Every step while the layers of ``steps`` steps fit in ``budget`` bytes; otherwise every
    s-th step (the smallest s that fits) and always the last one.
    """

    def __init__(self, n_cells: int = 0, steps: int = 0, budget: int = BUDGET) -> None:
        per_step = 2 * max(1, n_cells)  # at most two layers
        self.stride = max(1, -(-per_step * max(1, steps) // budget))
        self.names: list[str] = []
        self.layers: list[NDArray[np.uint8]] = []
        self.estimates: list[NDArray[np.uint8]] = []
        self.ks: list[int] = []
        self.last_k = 0  # the last step seen: saved from the final belief if skipped

    def add(self, belief: Any, k: int | None = None) -> None:
        k = len(self.ks) + 1 if k is None else int(k)
        self.last_k = k
        if (k - 1) % self.stride == 0:
            self._take(k, belief)

    def _take(self, k: int, belief: Any) -> None:
        layers = presence_layers(belief.maps())
        self.names = list(layers)
        q = [np.clip(np.rint(v * LEVELS), 0, LEVELS).astype(np.uint8) for v in layers.values()]
        self.layers.append(np.stack(q))
        self.estimates.append(np.packbits(belief.estimate_mask))
        self.ks.append(k)

    def save(self, path: Path, res: Any, sc: Any) -> None:
        if self.last_k and (not self.ks or self.last_k > self.ks[-1]):
            self._take(self.last_k, res.belief)  # the final step: the mission's own belief
        g = world(sc).grid
        k = np.asarray(res.columns["k"])
        poses = np.zeros((res.n_steps + 1, res.n_drones, 2))
        poses[0] = res.starts[:, :2]
        drone = np.asarray(res.columns["drone"])
        poses[k, drone, 0] = res.columns["x_m"]
        poses[k, drone, 1] = res.columns["y_m"]
        first = drone == 0
        rings: list[list[list[float]]] = []
        epsg = 0
        lonlat = np.zeros((0, 0, 2))
        geo = world(sc).placement
        if geo is not None:
            epsg = geo.epsg
            for part in getattr(geo.polygon, "geoms", [geo.polygon]):
                for ring in (part.exterior, *part.interiors):
                    rings.append(np.round(np.asarray(ring.coords), 1).tolist())
            lonlat = lonlat_lattice(geo, g.nx * g.cell_m, g.ny * g.cell_m)
        zones: list[list[list[float]]] = []
        air = world(sc).airspace
        if air is not None and air.zones_wkb is not None:
            import shapely

            z = shapely.from_wkb(air.zones_wkb)
            for part in getattr(z, "geoms", [z]):
                for ring in (part.exterior, *part.interiors):
                    zones.append(np.round(np.asarray(ring.coords)[:, :2], 1).tolist())
        pos = np.asarray(res.columns["pos"], dtype=np.float64)[first]
        truth = np.asarray(getattr(res, "truth_track", np.zeros((0, 0, 2))), dtype=np.float64)
        if truth.size == 0:
            truth = np.zeros((0, 0, 2))
        with open(path, "wb") as fh:
            np.savez_compressed(
                fh,
                layers=np.stack(self.layers) if self.layers else np.zeros((0, 1, g.n_cells), "u1"),
                estimates=np.stack(self.estimates) if self.estimates else np.zeros((0, 1), "u1"),
                names=np.array(self.names or ["P"]),
                ks=np.array(self.ks, dtype=np.int64),
                mask=g.active.reshape(g.ny, g.nx),
                shape=np.array([g.nx, g.ny]),
                cell_m=np.array(g.cell_m),
                poses=poses,
                targets=np.asarray(res.targets, dtype=np.float64).reshape(-1, 2),
                ospa_m=np.asarray(res.columns["ospa_m"])[first],
                n_estimates=np.asarray(res.columns["n_estimates"])[first],
                rings=np.array(json.dumps(rings)),
                zones=np.array(json.dumps(zones)),
                epsg=np.array(epsg),
                lonlat=lonlat,
                pos=pos,
                title=np.array(f"{sc.name}: {res.method}"),
                # a drift's objects at the start and at each step's time (SPEC §12.6)
                truth=truth,
            )


#: points per side of the lon/lat lattice the page interpolates the pointer's position in
LATTICE = 33


def lonlat_lattice(geo: Any, width_m: float, height_m: float) -> NDArray[np.float64]:
    """WGS84 ``(lon, lat)`` at ``LATTICE x LATTICE`` points evenly over the grid's extent
    (row j at ``y = j height / (LATTICE - 1)``): the page reads the pointer's longitude and
    latitude by bilinear interpolation in it (within 1e-6 degrees of the projection on
    areas up to a few hundred kilometres; tested against pyproj)."""
    xs = np.linspace(0.0, width_m, LATTICE)
    ys = np.linspace(0.0, height_m, LATTICE)
    x, y = np.meshgrid(xs, ys)
    lon, lat = geo.to_lonlat(x.ravel(), y.ravel())
    return np.stack([lon, lat], axis=-1).reshape(LATTICE, LATTICE, 2)


def _pack(a: NDArray) -> str:
    return base64.b64encode(zlib.compress(np.ascontiguousarray(a).tobytes(), 6)).decode("ascii")


#: each member of a history: its dtype kinds and number of dimensions (None: any)
MEMBERS: dict[str, tuple[str, int]] = {
    "layers": ("u", 3),
    "estimates": ("u", 2),
    "names": ("U", 1),
    "ks": ("i", 1),
    "mask": ("b", 2),
    "shape": ("i", 1),
    "cell_m": ("f", 0),
    "poses": ("f", 3),
    "targets": ("f", 2),
    "ospa_m": ("f", 1),
    "n_estimates": ("i", 1),
    "rings": ("U", 0),
    "epsg": ("i", 0),
    "title": ("U", 0),
    "lonlat": ("f", 3),  # since 0.3
    "pos": ("f", 1),  # since 0.3
    "zones": ("U", 0),  # since 0.3: the no-fly zones' rings, grid metres
    "truth": ("f", 3),  # since 0.4: a drift's objects at each step, (steps + 1, objects, 2)
}
OPTIONAL = frozenset({"lonlat", "pos", "zones", "truth"})
#: the most bytes a history's members may inflate to (a run keeps at most BUDGET of layers)
INFLATED_BYTES = 4 * BUDGET


def read_history(path: Path) -> dict[str, NDArray]:
    """The arrays of a ``history.npz``, validated before anything is inflated: a regular
    file within :data:`possearch.files.HISTORY_BYTES`, a zip whose directory lists the
    members of :data:`MEMBERS` (nothing else), each an ``.npy`` whose header's dtype and
    dimensions are the expected ones and whose declared size (header plus data) is the
    member's size in the directory and within the bound; then the shapes are checked
    against each other. A damaged or hostile file is one :class:`ExperimentError` line."""
    import zipfile

    def bad(why: str) -> ExperimentError:
        return ExperimentError(f"{path}: not a possearch history ({' '.join(why.split())})")

    try:
        regular_size(path, HISTORY_BYTES)
    except InputFileError as exc:
        raise bad(exc.problem) from None
    out: dict[str, NDArray] = {}
    try:
        with zipfile.ZipFile(path) as z:
            infos = {i.filename: i for i in z.infolist()}
            names = {n.removesuffix(".npy") for n in infos}
            if unknown := sorted(names - set(MEMBERS)):
                raise bad(f"unknown member {unknown[0]!r}")
            if missing := sorted(set(MEMBERS) - OPTIONAL - names):
                raise bad(f"missing member {missing[0]!r}")
            if sum(i.file_size for i in infos.values()) > INFLATED_BYTES:
                raise bad(f"its members inflate beyond {INFLATED_BYTES // 2**20} MiB")
            for name, info in infos.items():
                key = name.removesuffix(".npy")
                if info.flag_bits & 0x1:  # zipfile would ask for a password (RuntimeError)
                    raise bad(f"member {key!r} is encrypted")
                if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
                    raise bad(f"member {key!r} has compression method {info.compress_type}")
                with z.open(info) as fh:
                    version = np.lib.format.read_magic(fh)
                    if version not in ((1, 0), (2, 0)):
                        raise bad(f"member {key!r} is .npy format {version}")
                    header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                              else np.lib.format.read_array_header_2_0)  # fmt: skip
                    shape, _, dtype = header(fh, max_header_size=10_000)
                    kind, ndim = MEMBERS[key]
                    if dtype.kind != kind or len(shape) != ndim or dtype.hasobject:
                        raise bad(f"member {key!r} is {dtype} of {len(shape)} dimensions")
                    if fh.tell() + int(np.prod(shape)) * dtype.itemsize != info.file_size:
                        raise bad(f"member {key!r} is truncated or padded")
            for name, info in infos.items():  # sizes are sound: now inflate
                with z.open(info) as fh:
                    out[name.removesuffix(".npy")] = np.lib.format.read_array(
                        fh, allow_pickle=False
                    )
    except ExperimentError:
        raise
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile, zlib.error,
            NotImplementedError, RuntimeError) as exc:  # fmt: skip
        raise bad(f"{type(exc).__name__}: {exc}"[:120]) from None
    _check_shapes(out, bad)
    return out


def _check_shapes(h: dict[str, NDArray], bad: Any) -> None:
    if h["shape"].shape != (2,) or np.any(h["shape"] < 1):
        raise bad("member 'shape' is not two positive sizes")
    nx, ny = (int(v) for v in h["shape"])
    frames, n_names, n_cells = h["layers"].shape
    steps = h["poses"].shape[0] - 1
    checks = (
        (h["mask"].shape == (ny, nx), "mask"),
        (n_cells == nx * ny and n_names == h["names"].shape[0] >= 1, "layers"),
        (h["estimates"].shape == (frames, -(-n_cells // 8)), "estimates"),
        (h["ks"].shape == (frames,) and bool(np.all((h["ks"] >= 0) & (h["ks"] <= steps))), "ks"),
        (h["poses"].shape[2] == 2 and h["poses"].shape[1] >= 1, "poses"),
        (h["targets"].shape[1] == 2, "targets"),
        (h["ospa_m"].shape == (steps,) and h["n_estimates"].shape == (steps,), "ospa_m"),
        ("pos" not in h or h["pos"].shape == (steps,), "pos"),
        ("lonlat" not in h or h["lonlat"].shape[2] == 2, "lonlat"),
        (
            "truth" not in h
            or h["truth"].size == 0
            or h["truth"].shape[0] == steps + 1
            and h["truth"].shape[2] == 2,
            "truth",
        ),  # fmt: skip
        (bool(np.isfinite(h["cell_m"])) and float(h["cell_m"]) > 0, "cell_m"),
    )
    for ok, name in checks:
        if not ok:
            raise bad(f"member {name!r} does not fit the others")
    for name in ("rings", "zones"):
        if name not in h:
            h[f"{name}_parsed"] = []  # type: ignore[assignment]
            continue
        text = str(h[name])
        try:
            check_nesting(text)
            parsed = json.loads(text)
        except (InputFileError, ValueError, RecursionError):
            raise bad(f"member {name!r} is not a list of rings") from None
        ok = isinstance(parsed, list) and all(
            isinstance(r, list)
            and all(isinstance(p, list) and len(p) == 2
                    and all(isinstance(v, int | float) for v in p) for p in r)
            for r in parsed
        )  # fmt: skip
        if not ok:
            raise bad(f"member {name!r} is not a list of rings")
        h[f"{name}_parsed"] = parsed  # type: ignore[assignment]


def payload(run_dir: Path) -> dict[str, Any]:
    """What the page needs, from a run directory's ``history.npz`` (validated first, see
    :func:`read_history`)."""
    path = run_dir / "history.npz"
    if not path.is_file() and not path.is_symlink():
        raise ExperimentError(
            f"{run_dir}: holds no history.npz (a directory written by 'possearch run')"
        )
    h = read_history(path)
    nx, ny = (int(v) for v in h["shape"])
    layers = h["layers"]
    steps = int(layers.shape[0])
    if steps == 0:
        raise ExperimentError(f"{path}: the mission has no step to show")
    return {
        "title": str(h["title"]),
        "nx": nx,
        "ny": ny,
        "cell": float(h["cell_m"]),
        "names": [str(n) for n in h["names"]],
        "steps": int(h["poses"].shape[0]) - 1,
        "frames": steps,
        "ks": h["ks"].astype(int).tolist(),
        "mask": _pack(np.packbits(h["mask"].reshape(-1))),
        "layers": _pack(layers),
        "estimates": _pack(h["estimates"]),
        "estimateBytes": int(h["estimates"].shape[1]),
        "poses": np.round(h["poses"], 1).tolist(),
        "targets": np.round(h["targets"], 1).tolist(),
        "ospa": np.round(h["ospa_m"], 1).tolist(),
        "nEstimates": h["n_estimates"].astype(int).tolist(),
        "rings": h["rings_parsed"],
        "zones": h["zones_parsed"],
        "epsg": int(h["epsg"]),
        "lonlat": h["lonlat"].tolist() if "lonlat" in h else [],
        "pos": [None if v != v else round(float(v), 6) for v in h["pos"]] if "pos" in h else [],
        "truth": np.round(h["truth"], 1).tolist() if "truth" in h and h["truth"].size else [],
    }


#: how a page written by :func:`write_viewer` begins (what may be overwritten without --force)
MARK = b"<title>possearch: "


def write_viewer(run_dir: Path, out: Path | None = None, force: bool = False) -> Path:
    """Write ``mission.html`` (default inside ``run_dir``) and return its path. An existing
    file is replaced only if it is such a page (or ``force``); never a device, a directory
    or the run's own history."""
    target = out or run_dir / "mission.html"
    if same_file(target, run_dir / "history.npz"):
        raise ExperimentError(f"{target}: is the run's history; the page is not written over it")
    refuse_overwrite(target, starts_with(MARK, 512), force)
    data = payload(run_dir)
    page = PAGE.replace("__TITLE__", _escape(data["title"])).replace(
        "__DATA__", json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    )
    atomic_write_text(target, page)
    return target


def _escape(text: str) -> str:
    return text.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>possearch: __TITLE__</title>
<style>
 body { font: 14px system-ui, sans-serif; margin: 16px; color: #222; }
 h2 { margin: 0 0 4px 0; font-size: 18px; }
 #bar { display: flex; gap: 12px; align-items: center; flex-wrap: wrap; margin: 6px 0; }
 #step { width: 320px; }
 #main { display: flex; gap: 16px; align-items: flex-start; }
 #mapbox { position: relative; }
 #map { display: block; outline: 1px solid #999; image-rendering: pixelated; cursor: crosshair; }
 #scalebar { display: flex; align-items: center; gap: 6px; margin-top: 4px; font-size: 12px; }
 #scaleline { height: 6px; border: 2px solid #222; border-top: none; box-sizing: border-box; }
 #side { width: 320px; flex: none; }
 #chart { display: block; border: 1px solid #ccc; }
 #readout { font: 12px ui-monospace, monospace; margin: 6px 0; min-height: 2.6em; }
 #legend { display: flex; align-items: center; gap: 6px; }
 #ramp { width: 160px; height: 12px; border: 1px solid #999; }
 .key div { margin: 2px 0; }
 .key span { display: inline-block; width: 10px; height: 10px; margin-right: 6px; }
 @media (max-width: 1099px) { #main { flex-direction: column; } #side { width: 100%; } }
</style>
</head>
<body>
<h2>__TITLE__</h2>
<div id="bar">
 <button id="play" type="button" title="space">play</button>
 <input id="step" type="range" min="0" max="0" value="0" aria-label="step">
 <span id="status">loading...</span>
 <label>layer <select id="layer"></select></label>
 <span id="legend">0 <canvas id="ramp" width="160" height="12"></canvas> 1</span>
</div>
<div id="main">
 <div id="mapbox">
  <canvas id="map" width="10" height="10"></canvas>
  <div id="scalebar"><div id="scaleline"></div><span id="scaletext"></span></div>
 </div>
 <div id="side">
  <canvas id="chart" width="320" height="170" aria-label="OSPA and POS against the step"></canvas>
  <div id="readout">point at the map for its coordinates</div>
  <div class="key">
   <div><span style="background:#e8175d"></span>estimates at this step (squares, on top)</div>
   <div><span style="background:#fff;border:2px solid #111"></span>true targets (crosses)</div>
   <div><span style="background:#fff;border:1px solid #000"></span>drone path, drone now
    <span style="background:#ff8c00;margin-left:6px"></span></div>
   <div><span style="background:#bbb"></span>not searched (outside the area)</div>
   <div id="zoneKey" hidden><span style="background:rgba(213,94,0,0.35);border:1px solid
    #d55e00"></span>no-fly zones</div>
   <div>chart: <b style="color:#0072B2">OSPA (km)</b>, <b style="color:#D55E00">POS</b>;
    the line marks this step. Keys: arrows step, space plays.</div>
  </div>
  <p id="note"></p>
 </div>
</div>
<script>
"use strict";
const D = __DATA__;
const VIRIDIS = [[68,1,84],[72,40,120],[62,74,137],[49,104,142],[38,130,142],[31,158,137],
  [53,183,121],[109,205,89],[180,222,44],[253,231,37]];
function colour(v) {
  const t = v / 255 * (VIRIDIS.length - 1), i = Math.min(Math.floor(t), VIRIDIS.length - 2);
  const f = t - i, a = VIRIDIS[i], b = VIRIDIS[i + 1];
  return [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * (b[2] - a[2])];
}
async function inflate(text) {
  const bytes = Uint8Array.from(atob(text), c => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new Uint8Array(await new Response(stream).arrayBuffer());
}
function bit(packed, offset, i) { return (packed[offset + (i >> 3)] >> (7 - (i & 7))) & 1; }
const V = window.possearchViewer = { ready: false, step: 1, drawnStep: 0, layer: D.names[0],
                                     frame: 0, cellPixels: 0, scaleBar: null, pointer: null,
                                     chartMarkerX: null };
const map = document.getElementById("map"), ctx = map.getContext("2d");
const chart = document.getElementById("chart"), cht = chart.getContext("2d");
const slider = document.getElementById("step"), status = document.getElementById("status");
const select = document.getElementById("layer"), readout = document.getElementById("readout");
const playButton = document.getElementById("play");
const n = D.nx * D.ny, widthM = D.nx * D.cell, heightM = D.ny * D.cell;
const cells = document.createElement("canvas"); cells.width = D.nx; cells.height = D.ny;
const cctx = cells.getContext("2d"), image = cctx.createImageData(D.nx, D.ny);
let mask, layers, estimates, timer = null, scale = 1, cssW = 10, cssH = 10;
const px = x => x / D.cell * scale, py = y => cssH - y / D.cell * scale;
function layout() {  // the map fills the room it has, aspect kept (cells stay square)
  const wide = window.innerWidth >= 1100, room = document.getElementById("main").clientWidth;
  const availW = Math.max(50, wide ? room - 320 - 16 : room);
  const top = document.getElementById("mapbox").getBoundingClientRect().top + window.scrollY;
  const availH = Math.max(50, window.innerHeight - top - 34);
  let s = Math.min(availW / D.nx, availH / D.ny);
  if (s * D.nx < 0.7 * availW) s = 0.7 * availW / D.nx;  // a tall area: the page scrolls
  cssW = Math.max(1, Math.floor(s * D.nx)); scale = cssW / D.nx; cssH = D.ny * scale;
  const dpr = window.devicePixelRatio || 1;
  map.width = Math.round(cssW * dpr); map.height = Math.round(cssH * dpr);
  map.style.width = cssW + "px"; map.style.height = cssH + "px";
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  V.cellPixels = scale;
  const want = widthM / 5, p10 = Math.pow(10, Math.floor(Math.log10(want)));
  const metres = [5, 2, 1].map(m => m * p10).find(m => m <= want) || p10;
  const line = document.getElementById("scaleline"), pixels = metres / D.cell * scale;
  line.style.width = pixels + "px";
  document.getElementById("scaletext").textContent =
    metres >= 1000 ? `${metres / 1000} km` : `${metres} m`;
  V.scaleBar = { metres: metres, pixels: pixels };
  const cw = Math.min(320, room);
  chart.width = Math.round(cw * dpr); chart.height = Math.round(170 * dpr);
  chart.style.width = cw + "px"; chart.style.height = "170px";
  cht.setTransform(dpr, 0, 0, dpr, 0, 0);
}
function drawChart(k) {
  const w = parseFloat(chart.style.width), h = 170, l = 40, r = 34, t = 10, b = 24;
  cht.clearRect(0, 0, w, h);
  const top = Math.max(1e-9, ...D.ospa) / 1000, steps = Math.max(1, D.steps);
  const X = s => l + (s - 1) / Math.max(1, steps - 1) * (w - l - r);
  cht.strokeStyle = "#999"; cht.lineWidth = 1; cht.strokeRect(l, t, w - l - r, h - t - b);
  cht.fillStyle = "#222"; cht.font = "11px system-ui, sans-serif";
  cht.fillText(top.toFixed(1), 4, t + 8); cht.fillText("0", 4, h - b);
  cht.fillText("step", w / 2 - 10, h - 6); cht.fillText("1", l - 3, h - b + 12);
  cht.fillText(String(steps), w - r - 12, h - b + 12);
  const series = [[D.ospa.map(v => v / 1000 / top), "#0072B2"]];
  if (D.pos.length && D.pos.some(v => v !== null)) {
    series.push([D.pos, "#D55E00"]);
    cht.fillText("1", w - r + 4, t + 8); cht.fillText("0", w - r + 4, h - b);
  }
  for (const [values, stroke] of series) {
    cht.strokeStyle = stroke; cht.lineWidth = 1.6; cht.beginPath();
    let on = false;
    values.forEach((v, i) => {
      if (v === null) { on = false; return; }
      const x = X(i + 1), y = h - b - v * (h - t - b);
      on ? cht.lineTo(x, y) : cht.moveTo(x, y); on = true;
    });
    cht.stroke();
  }
  const mx = X(k);
  cht.strokeStyle = "#222"; cht.lineWidth = 1; cht.setLineDash([3, 2]);
  cht.beginPath(); cht.moveTo(mx, t); cht.lineTo(mx, h - b); cht.stroke(); cht.setLineDash([]);
  V.chartMarkerX = mx;
  chart.dataset.marker = String(mx);
}
function draw() {
  const f = V.frame, k = D.ks[f], li = D.names.indexOf(V.layer);
  const base = (f * D.names.length + li) * n;
  for (let j = 0; j < D.ny; j++) {
    for (let i = 0; i < D.nx; i++) {
      const c = j * D.nx + i, o = ((D.ny - 1 - j) * D.nx + i) * 4;
      const rgb = bit(mask, 0, c) ? colour(layers[base + c]) : [187, 187, 187];
      image.data[o] = rgb[0]; image.data[o + 1] = rgb[1]; image.data[o + 2] = rgb[2];
      image.data[o + 3] = 255;
    }
  }
  cctx.putImageData(image, 0, 0);
  ctx.imageSmoothingEnabled = false;
  ctx.clearRect(0, 0, cssW, cssH);
  ctx.drawImage(cells, 0, 0, cssW, cssH);
  if (D.zones.length) {  // no-fly zones: translucent red, even-odd over their rings
    ctx.beginPath();
    for (const ring of D.zones)
      ring.forEach((p, i) => i ? ctx.lineTo(px(p[0]), py(p[1])) : ctx.moveTo(px(p[0]), py(p[1])));
    ctx.fillStyle = "rgba(213, 94, 0, 0.35)"; ctx.fill("evenodd");
    ctx.lineWidth = 1.5; ctx.strokeStyle = "#d55e00"; ctx.stroke();
  }
  ctx.lineWidth = 1.5; ctx.strokeStyle = "#333";
  for (const ring of D.rings) {
    ctx.beginPath();
    ring.forEach((p, i) => i ? ctx.lineTo(px(p[0]), py(p[1])) : ctx.moveTo(px(p[0]), py(p[1])));
    ctx.stroke();
  }
  const arm = Math.max(4, Math.min(8, scale * 0.35));
  for (const [colourOf, width] of [["#111", 4], ["#fff", 1.8]]) {  // white cross, dark halo
    ctx.strokeStyle = colourOf; ctx.lineWidth = width;
    for (const t of (D.truth.length ? D.truth[k] : D.targets)) {  // a drift: where it is now
      const x = px(t[0]), y = py(t[1]);
      ctx.beginPath(); ctx.moveTo(x - arm, y - arm); ctx.lineTo(x + arm, y + arm);
      ctx.moveTo(x - arm, y + arm); ctx.lineTo(x + arm, y - arm); ctx.stroke();
    }
  }
  const eo = f * D.estimateBytes, half = Math.max(5, scale * 0.5);
  for (const [colourOf, width] of [["#fff", 4.5], ["#e8175d", 2.5]]) {  // above the targets
    ctx.strokeStyle = colourOf; ctx.lineWidth = width;
    for (let c = 0; c < n; c++) {
      if (bit(estimates, eo, c)) {
        const x = (c % D.nx + 0.5) * D.cell, y = (Math.floor(c / D.nx) + 0.5) * D.cell;
        ctx.strokeRect(px(x) - half, py(y) - half, 2 * half, 2 * half);
      }
    }
  }
  const drones = D.poses[0].length;
  for (let d = 0; d < drones; d++) {
    ctx.strokeStyle = "#fff"; ctx.lineWidth = 1.5; ctx.beginPath();
    for (let s = 0; s <= k; s++) {
      const p = D.poses[s][d];
      s ? ctx.lineTo(px(p[0]), py(p[1])) : ctx.moveTo(px(p[0]), py(p[1]));
    }
    ctx.stroke();
    const p = D.poses[k][d];
    ctx.fillStyle = "#ff8c00"; ctx.beginPath();
    ctx.arc(px(p[0]), py(p[1]), 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  }
  const km = (D.ospa[k - 1] / 1000).toFixed(2), pos = D.pos.length ? D.pos[k - 1] : null;
  status.textContent = `step ${k} / ${D.steps} \u00b7 OSPA ${km} km` +
    (pos === null ? "" : ` \u00b7 POS ${pos.toFixed(3)}`) +
    ` \u00b7 ${D.nEstimates[k - 1]} estimates`;
  slider.value = String(f);
  map.dataset.step = String(k);
  V.step = k;
  V.drawnStep = k;
  drawChart(k);
}
function lonlatAt(x, y) {  // bilinear in the lattice the run computed with the projection
  const L = D.lonlat, m = L.length;
  const gx = Math.min(m - 1, Math.max(0, x / widthM * (m - 1)));
  const gy = Math.min(m - 1, Math.max(0, y / heightM * (m - 1)));
  const i = Math.min(m - 2, Math.floor(gx)), j = Math.min(m - 2, Math.floor(gy));
  const fx = gx - i, fy = gy - j, out = [0, 0];
  for (let q = 0; q < 2; q++) {
    out[q] = (1 - fx) * (1 - fy) * L[j][i][q] + fx * (1 - fy) * L[j][i + 1][q] +
             (1 - fx) * fy * L[j + 1][i][q] + fx * fy * L[j + 1][i + 1][q];
  }
  return out;
}
map.addEventListener("mousemove", ev => {
  const rect = map.getBoundingClientRect();
  const x = (ev.clientX - rect.left) / scale * D.cell;
  const y = (rect.top + cssH - ev.clientY) / scale * D.cell;
  if (x < 0 || y < 0 || x > widthM || y > heightM) return;
  const p = { x: x, y: y, lon: null, lat: null };
  let text = `x ${x.toFixed(0)} m, y ${y.toFixed(0)} m`;
  if (D.lonlat.length) {
    [p.lon, p.lat] = lonlatAt(x, y);
    text += `\nlon ${p.lon.toFixed(6)}, lat ${p.lat.toFixed(6)}`;
  }
  const c = Math.floor(y / D.cell) * D.nx + Math.floor(x / D.cell);
  if (layers && bit(mask, 0, c)) {
    const v = layers[(V.frame * D.names.length + D.names.indexOf(V.layer)) * n + c] / 255;
    text += ` \u00b7 ${V.layer} ${v.toFixed(2)}`;
  }
  readout.textContent = text;
  readout.style.whiteSpace = "pre";
  V.pointer = p;
});
V.setFrame = f => { V.frame = Math.min(D.frames - 1, Math.max(0, Math.round(f))); draw(); };
V.setStep = k => {  // the last recorded frame at or before step k
  let f = 0;
  while (f + 1 < D.frames && D.ks[f + 1] <= k) f++;
  V.setFrame(f);
};
V.setLayer = name => {
  if (D.names.includes(name)) { V.layer = name; select.value = name; draw(); }
};
function togglePlay() {
  if (timer) { clearInterval(timer); timer = null; playButton.textContent = "play"; return; }
  if (V.frame >= D.frames - 1) V.setFrame(0);
  playButton.textContent = "pause";
  timer = setInterval(() => {
    if (V.frame >= D.frames - 1) {
      clearInterval(timer); timer = null; playButton.textContent = "play";
    } else V.setFrame(V.frame + 1);
  }, 80);
}
V.playing = () => timer !== null;
slider.addEventListener("input", () => V.setFrame(Number(slider.value)));
select.addEventListener("change", () => V.setLayer(select.value));
playButton.addEventListener("click", togglePlay);
document.addEventListener("keydown", ev => {
  if (!V.ready || ev.target === select) return;
  if ((ev.key === "ArrowRight" || ev.key === "ArrowLeft") && ev.target !== slider) {
    V.setFrame(V.frame + (ev.key === "ArrowRight" ? 1 : -1)); ev.preventDefault();
  } else if (ev.key === " " && ev.target !== playButton) {
    togglePlay(); ev.preventDefault();
  }
});
window.addEventListener("resize", () => { if (V.ready) { layout(); draw(); } });
(async () => {
  [mask, layers, estimates] = await Promise.all([inflate(D.mask), inflate(D.layers),
                                                 inflate(D.estimates)]);
  for (const name of D.names) {
    const o = document.createElement("option"); o.value = o.textContent = name; select.append(o);
  }
  const ramp = document.getElementById("ramp").getContext("2d");
  for (let x = 0; x < 160; x++) {
    const c = colour(x / 159 * 255); ramp.fillStyle = `rgb(${c[0]},${c[1]},${c[2]})`;
    ramp.fillRect(x, 0, 1, 12);
  }
  slider.min = "0";
  slider.max = String(D.frames - 1);
  document.getElementById("zoneKey").hidden = !D.zones.length;
  document.getElementById("note").textContent = `${D.nx} x ${D.ny} cells of ${D.cell} m` +
    (D.epsg ? `, EPSG:${D.epsg}` : "") + `; layer values in 256 levels` +
    (D.frames < D.steps ? `; maps of ${D.frames} of the ${D.steps} steps.` : ".");
  layout();
  V.setFrame(D.frames - 1);
  V.ready = true;
})();
</script>
</body>
</html>
"""


# -- the page as a writer (possearch.writers, kind "viewer"): possearch view runs every one ------
@dataclass(frozen=True)
class ViewerOutput:
    """What the viewer's writers read: the run's directory, where the page goes (None: inside
    the run's directory) and whether an existing file may be replaced."""

    run_dir: Path
    out: Path | None = None
    force: bool = False


def _page(ctx: ViewerOutput) -> list[str]:
    return [str(write_viewer(ctx.run_dir, ctx.out, force=ctx.force))]


def write_view(run_dir: Path, out: Path | None = None, force: bool = False) -> list[str]:
    """Every ``"viewer"`` writer (the page first, then what packages add) for ``run_dir``;
    returns the paths written."""
    ctx = ViewerOutput(run_dir, out, force)
    written: list[str] = []
    for w in writers("viewer"):
        written += w.write(ctx)
    return written


register_writer("viewer", "page", _page, "mission.html: the run in the browser", stage=0)
