"""The bake's files for engines and for the paper's formats: coordinate, jump and force
textures (PNG and lossless EXR), the sidecar ``bake.json``, the contact sheet, and a frame's
normal map in the user's convention. Written through :mod:`dropsim.base.files` (atomic)."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from ..base.files import write_exr, write_json, write_png

__all__ = [
    "encode_sign_alpha", "decode_sign_alpha", "encode_coords", "decode_coords", "encode_jump",
    "export_bake", "contact_sheet", "island_colours", "encode_normal_png", "bake_to_folder",
]


# ---------------------------------------------------------------------- paper encodings
#: alpha band of each sign pattern, table 1 of the paper: index k = 4 [x<0] + 2 [y<0] + [z<0]
SIGN_ALPHA_BANDS = [(0.1 * (k + 1), 0.1 * (k + 1) + 0.09) for k in range(8)]


def encode_sign_alpha(xyz: np.ndarray) -> np.ndarray:
    """Alpha value (centre of the table-1 band) for the signs of (..., 3) coordinates."""
    x = np.asarray(xyz)
    k = 4 * (x[..., 0] < 0) + 2 * (x[..., 1] < 0) + (x[..., 2] < 0)
    return 0.1 * (k + 1) + 0.045


def decode_sign_alpha(alpha: np.ndarray) -> np.ndarray:
    """(..., 3) signs (+1 / -1) from alpha in [0, 1]; 0 where alpha is below the first band."""
    a = np.asarray(alpha, dtype=float)
    k = np.floor(a * 10.0 + 1e-6).astype(int) - 1
    valid = (k >= 0) & (k <= 7)
    k = np.clip(k, 0, 7)
    s = np.stack([(k >> 2) & 1, (k >> 1) & 1, k & 1], -1)
    return np.where(valid[..., None], 1 - 2 * s, 0)


def encode_coords(position: np.ndarray, mask: np.ndarray, v_max: float) -> np.ndarray:
    """RGBA coordinate-transform texture (eq. 2 and table 1): |xyz| / v_max and the sign code.

    Alpha 0 marks texels off the surface.
    """
    rgba = np.zeros(position.shape[:-1] + (4,), dtype=np.float64)
    rgba[..., :3] = np.abs(position) / v_max
    rgba[..., 3] = encode_sign_alpha(position)
    rgba[~mask] = 0.0
    return rgba


def decode_coords(rgba: np.ndarray, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Object-space positions and the on-surface mask from an RGBA texture of floats in [0, 1]."""
    s = decode_sign_alpha(rgba[..., 3])
    return rgba[..., :3] * v_max * s, (s != 0).all(axis=-1)


def encode_jump(atlas) -> np.ndarray:
    """RGB jump texture of the paper: R, G = partner uv, B = 1 on the surface.

    Texels in the band of a seam hold their partner; texels on the surface elsewhere hold their
    own uv (no jump); texels off the surface with no partner (beyond an open border, or far
    from any island) hold (0, 0, 0): a droplet there leaves the surface.
    """
    m = atlas.mask
    rgb = np.zeros(atlas.tri.shape + (3,), dtype=np.float64)
    rgb[..., :2] = np.where(m[..., None], atlas.texel_uv(), 0.0)
    has = (atlas.jump_edge >= 0) & (atlas.jump_uv[..., 0] >= 0)
    rgb[has, :2] = np.clip(atlas.jump_uv[has], 0.0, 1.0)
    rgb[..., 2] = m
    return rgb


# ---------------------------------------------------------------------- colours / sheet
def island_colours(n: int, seed: int = 7) -> np.ndarray:
    """(n, 3) distinct bright colours (golden-angle hues), uint8."""
    import colorsys

    h = (np.arange(n) * 0.618033988749895 + 0.11) % 1.0
    rng = np.random.default_rng(seed)
    s = 0.55 + 0.35 * rng.random(n)
    return np.array([colorsys.hsv_to_rgb(hh, ss, 0.95) for hh, ss in zip(h, s)]) * 255


def _diverging(x, scale):
    t = np.clip(np.asarray(x) / max(scale, 1e-30), -1, 1)
    r = np.where(t > 0, 1.0, 1.0 + t)
    b = np.where(t < 0, 1.0, 1.0 - t)
    g = 1.0 - np.abs(t)
    return np.stack([r, g, b], -1)


def contact_sheet(atlas, force=None, panel: int = 512) -> np.ndarray:
    """(H, W, 3) uint8 sheet of labelled panels, v = 1 at the top of each panel.

    Panels: islands with seams (twin edges drawn in the same colour, open borders white), the
    partner map (each band texel coloured by the island its partner lies on), the jump texture
    as exported, position, normal, mean curvature, and the force field when given.
    """
    import cv2
    from PIL import Image, ImageDraw

    R = atlas.resolution
    m = atlas.mask
    col = island_colours(atlas.n_islands) / 255.0
    grey = np.full(atlas.tri.shape + (3,), 0.12)

    isl = grey.copy()
    isl[m] = col[atlas.island[m]] * 0.75
    # partner map: band texels in the colour of the partner's island
    pm = grey.copy()
    pm[m] = col[atlas.island[m]] * 0.25
    has = (atlas.jump_edge >= 0) & (atlas.jump_uv[..., 0] >= 0)
    he = atlas.jump_edge[has]
    tw = atlas.he_twin[he]
    pm[has] = col[atlas.he_island[tw]]
    nop = (atlas.jump_edge >= 0) & ~has
    pm[nop] = (1.0, 1.0, 1.0)
    jump = encode_jump(atlas)
    lo, hi = atlas.vertices.min(0), atlas.vertices.max(0)
    pos = np.where(m[..., None], (atlas.position - lo) / np.maximum(hi - lo, 1e-30), 0.12)
    nrm = np.where(m[..., None], 0.5 + 0.5 * atlas.normal, 0.12)
    H = atlas.mean_curvature
    hs = float(np.percentile(np.abs(H), 95)) if len(H) else 1.0
    curv = np.where(m[..., None], _diverging(H[np.maximum(atlas.tri, 0)], hs), 0.12)
    panels = [("islands + seams (twins share a colour)", isl),
              ("partner island of each band texel", pm),
              ("jump texture (R,G partner uv; B on surface)", jump),
              ("position (object space)", pos), ("normal", nrm),
              (f"mean curvature (+-{hs:.3g} 1/m)", curv)]
    if force is not None:
        fmax = float(np.abs(force).max()) or 1.0
        panels.append((f"force field (0.5 + F/2|F|max, {fmax:.3g} N)", np.where(
            m[..., None], 0.5 + 0.5 * force / fmax, 0.12)))

    def to_img(a):
        a = np.clip(a[::-1] * 255, 0, 255).astype(np.uint8)
        return cv2.resize(np.ascontiguousarray(a), (panel, panel),
                          interpolation=cv2.INTER_NEAREST if R >= panel else cv2.INTER_NEAREST)

    imgs = [to_img(a) for _, a in panels]
    # seam lines on the first panel: twins in the same (hashed) colour
    s = panel
    first = imgs[0]
    uv = atlas.he_uv
    rng = np.random.default_rng(3)
    pair_col = (rng.random((len(uv), 3)) * 200 + 55).astype(int)
    for h in range(len(uv)):
        t = atlas.he_twin[h]
        c = (255, 255, 255) if t < 0 else tuple(int(x) for x in pair_col[min(h, t)])
        p0 = (int(uv[h, 0, 0] * s), int((1 - uv[h, 0, 1]) * s))
        p1 = (int(uv[h, 1, 0] * s), int((1 - uv[h, 1, 1]) * s))
        cv2.line(first, p0, p1, c, 1, cv2.LINE_AA)
    cols = 3
    rows = (len(imgs) + cols - 1) // cols
    label_h = 22
    sheet = Image.new("RGB", (cols * (s + 8) + 8, rows * (s + label_h + 8) + 8), (24, 24, 24))
    draw = ImageDraw.Draw(sheet)
    for k, ((title, _), im) in enumerate(zip(panels, imgs)):
        x = 8 + (k % cols) * (s + 8)
        y = 8 + (k // cols) * (s + label_h + 8)
        draw.text((x + 2, y + 4), title, fill=(230, 230, 230))
        sheet.paste(Image.fromarray(im), (x, y + label_h))
    return np.asarray(sheet)


# ---------------------------------------------------------------------- the bake's files
def _stored_key(path):
    """Key of the atlas stored at ``path`` (reads only its metadata), or None."""
    try:
        with np.load(path, allow_pickle=False) as z:
            return json.loads(str(z["__meta__"])).get("key")
    except Exception:
        return None


def export_bake(atlas, out_dir, *, gravity=(0.0, -9.81, 0.0), wind=(0.0, 0.0, 0.0), mass=1e-5,
                bits: int = 16, sheet: bool = True, mesh: bool = True) -> dict:
    """Write the paper's formats, lossless EXR versions, a contact sheet and (``mesh``) the
    mesh with the atlas's UVs (``NAME.obj``, ``NAME.glb``) into ``out_dir``.

    Returns the sidecar dictionary written as ``bake.json``.
    """
    from ..physics.forces import force_field

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if _stored_key(out / "atlas.npz") != atlas.key:
        atlas.save(out / "atlas.npz")
    R, m = atlas.resolution, atlas.mask
    vmax = atlas.v_max
    files = {}
    # coordinate transform (eq. 2, table 1)
    write_png(out / "coords.png", encode_coords(atlas.position, m, vmax), bits=8)
    files["coords.png"] = {"kind": "coords", "bits": 8, "channels": "RGBA",
                           "encoding": "RGB = |x,y,z| / v_max; A = table-1 sign band, 0 off surface"}
    # jump texture
    write_png(out / "jump.png", encode_jump(atlas), bits=bits)
    files["jump.png"] = {"kind": "jump", "bits": bits, "channels": "RGB",
                         "encoding": "R,G = partner uv (own uv where no jump; 0 off surface with "
                                     "no partner); B = on surface"}
    # force field (eq. 12)
    F = force_field(atlas, gravity, wind, mass)
    fmax = float(np.abs(F).max()) or 1.0
    write_png(out / "force.png", np.where(m[..., None], 0.5 + 0.5 * F / fmax, 0.0), bits=bits)
    files["force.png"] = {"kind": "force", "bits": bits, "channels": "RGB",
                          "encoding": "0.5 + 0.5 (F_u, F_v, F_n) / f_max", "f_max_N": fmax}
    # lossless float versions, one quantity a file, channels named R, G, B, A (vectors) or Y
    # (scalars) so that every EXR reader (OpenEXR, OpenCV, Blender, Nuke) maps them
    tri = np.maximum(atlas.tri, 0)
    J = np.where(m[..., None, None], atlas.jacobian[tri], 0.0)
    S = np.where(m[..., None, None], atlas.shape[tri], 0.0)
    on = m.astype(np.float32)
    he = atlas.jump_edge
    hm = np.where((he >= 0)[..., None, None], atlas.he_map[np.maximum(he, 0)], 0.0)
    exrs = {
        "force.exr": ((F[..., 0], F[..., 1], F[..., 2]), "N",
                      "R, G, B = F_u, F_v, F_n: the eq. 12 force in the texel's (T, B, N) frame"),
        "position.exr": ((*np.moveaxis(atlas.position, -1, 0), on), "m",
                         "R, G, B = x, y, z object-space position; A = 1 on the surface"),
        "normal.exr": (tuple(np.moveaxis(atlas.normal, -1, 0)), "",
                       "R, G, B = unit normal (object space); 0 off the surface"),
        "dpdu.exr": (tuple(np.moveaxis(J[..., 0], -1, 0)), "m per uv unit",
                     "R, G, B = dP/du (x, y, z)"),
        "dpdv.exr": (tuple(np.moveaxis(J[..., 1], -1, 0)), "m per uv unit",
                     "R, G, B = dP/dv (x, y, z)"),
        "shape.exr": ((S[..., 0, 0], S[..., 0, 1], S[..., 1, 1]), "1/m",
                      "R, G, B = shape operator II00, II01, II11 in the (T, B) basis"),
        "ids.exr": ((atlas.island, atlas.tri, on), "",
                    "R = island id, G = triangle id (-1 off the surface, exact as float32 up to "
                    "2^24), B = 1 on the surface"),
        "jump.exr": ((atlas.jump_uv[..., 0], atlas.jump_uv[..., 1], atlas.jump_side, on), "uv",
                     "R, G = partner uv (-1: no partner); B = side (+1 on the island, -1 off it, "
                     "0 outside the band); A = 1 on the surface"),
        "jump_edge.exr": ((he,), "", "Y = border half-edge id of the band texel, -1 outside the "
                                     "band (atlas.npz holds the half-edge table)"),
        "jump_map.exr": ((hm[..., 0, 0], hm[..., 0, 1], hm[..., 1, 0], hm[..., 1, 1]), "",
                         "R, G, B, A = M00, M01, M10, M11: the uv step map into the partner "
                         "island (0 outside the band)"),
    }
    for name, (planes, unit, enc) in exrs.items():
        names = ("Y",) if len(planes) == 1 else "RGBA"[:len(planes)]
        write_exr(out / name, dict(zip(names, planes)))
        files[name] = {"kind": name[:-4], "channels": list(names), "unit": unit,
                       "encoding": enc}
    if mesh:
        from .meshfile import export_mesh

        for p in export_mesh(atlas, out):
            files[p.name] = {"kind": "mesh", "format": p.suffix[1:],
                             "encoding": "the mesh with the UVs the maps use, object space, m"}
    if sheet:
        write_png(out / "contact_sheet.png", contact_sheet(atlas, force=F), bits=8, flip=False)
        files["contact_sheet.png"] = {"kind": "sheet"}
    meta = {
        "format": "dropsim-bake", "version": 1, "atlas": "atlas.npz",
        "resolution": R, "band_texels": atlas.band, "v_max": vmax, "key": atlas.key,
        "orientation": "row 0 of each image is v = 1 (top); texel (i, j) centre at "
                       "((i + 0.5) / R, 1 - (j + 0.5) / R) in image coordinates",
        "sign_alpha_bands": {f"{'-' if k & 4 else '+'}{'-' if k & 2 else '+'}{'-' if k & 1 else '+'}":
                             list(map(lambda x: round(x, 3), b))
                             for k, b in enumerate(SIGN_ALPHA_BANDS)},
        "gravity": list(map(float, gravity)), "wind": list(map(float, wind)), "mass_kg": mass,
        "files": files, "summary": atlas.summary(),
    }
    write_json(out / "bake.json", meta)
    return meta


def encode_normal_png(path, maps, params, level: int | None = None) -> Path:
    """Write a frame's normal map as PNG in the convention and depth of ``params`` (MapParams);
    ``level``: zlib's, as in :func:`dropsim.base.files.write_png`."""
    from ..maps.normal import encode_normal

    img = encode_normal(maps.normal, params.normal_convention, height=maps.height)
    return write_png(path, img, bits=params.normal_bits, level=level)


def bake_to_folder(mesh_path: str, resolution: int, out: Path, *, band: int | None = None,
             scale: float = 1.0, unwrap: bool = False, gravity=(0.0, -9.81, 0.0),
             wind=(0.0, 0.0, 0.0), mass: float = 1e-5, bits: int = 16, device: str | None = None,
             say=print):
    """Bake (or reuse the cached bake in ``out/atlas.npz``) and export (``dropsim bake``);
    returns (atlas, meta). ``say(text)`` reports each part."""
    from ..geometry.atlas import bake_cached
    from ..geometry.load import load_mesh
    from ..base.safety import check_memory
    from .scenefile import BYTES_PER_TEXEL

    if mass <= 0 or not mass < 1.0:
        raise ValueError(f"--mass={mass}: must be in (0, 1) kg")
    if not 8 <= resolution <= 16384:
        raise ValueError(f"--resolution={resolution}: must be between 8 and 16384 texels")
    check_memory(f"baking and exporting {resolution}x{resolution} textures",
                 resolution ** 2 * BYTES_PER_TEXEL, "lower the resolution (-r)")
    t0 = time.perf_counter()
    mesh = load_mesh(mesh_path, scale=scale, unwrap=unwrap)
    s = mesh.summary()
    say(f"mesh [bold]{s['name']}[/]: {s['faces']:,} faces, {s['islands']} UV islands, "
                  f"{s['seam_edges']} seam edges, {s['border_edges']} open border edges, "
                  f"{s['extent_m']:.3g} m across")
    atlas, reused = bake_cached(mesh, resolution, band, path=out / "atlas.npz", device=device)
    t1 = time.perf_counter()
    say(("reused cached bake " if reused else "baked ") +
                  f"{out / 'atlas.npz'} ({t1 - t0:.2f} s)")
    meta = export_bake(atlas, out, gravity=gravity, wind=wind, mass=mass, bits=bits)
    say(f"wrote {len(meta['files']) + 2} files to {out}/ ({time.perf_counter() - t1:.2f} s)")
    return atlas, meta
