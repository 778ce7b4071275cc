"""The built-in depth-conditioned generator: new appearance, same geometry.

From a view's metric depth and part masks it computes surface normals, gives every link a material named by the
prompt (wood grain, brushed metal, speckled plastic, glass, ...) as a solid procedural texture on the 3D points,
relights it with random lights, replaces the background with the prompt's setting, and jitters the photometry.
Geometry never moves: the foreground is exactly the rendered silhouette, so part masks and NPCS still line up.
"""

from __future__ import annotations

import colorsys

import cv2
import numpy as np

from pipeline.generate.prompts import MATERIALS, SETTINGS, PromptChoice, view_prompt
from pipeline.geometry.camera import backproject


def surface_normals(points: np.ndarray, fg: np.ndarray) -> np.ndarray:
    """(H,W,3) unit normals (camera frame, facing the camera) from (H,W,3) camera-frame points; 0 off `fg`."""
    dv = np.zeros_like(points)
    du = np.zeros_like(points)
    dv[1:-1] = points[2:] - points[:-2]
    du[:, 1:-1] = points[:, 2:] - points[:, :-2]
    n = np.cross(du, dv)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(norm > 1e-12, n / np.maximum(norm, 1e-12), np.array([0.0, 0.0, -1.0]))
    flip = np.einsum("hwc,hwc->hw", n, points) > 0  # make normals face the camera (towards -p)
    n[flip] *= -1
    n[~fg] = 0.0
    return n


def _solid_noise(rng: np.random.Generator, p: np.ndarray, scale: float, octaves: int = 5) -> np.ndarray:
    """Smooth 3D noise in [-1, 1] at points p (M,3) metres: a sum of random plane waves (fBm-like)."""
    out = np.zeros(len(p))
    total = 0.0
    for o in range(octaves):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        freq = scale * (2.0**o) * rng.uniform(0.7, 1.3)
        amp = 0.5**o
        out += amp * np.sin(p @ d * freq * 2 * np.pi + rng.uniform(0, 2 * np.pi))
        total += amp
    return out / total


def _texture(rng: np.random.Generator, kind: str, p: np.ndarray, base: np.ndarray) -> np.ndarray:
    """(M,3) albedo at points p (M,3) for a texture kind around the base colour (3,)."""
    if kind == "wood":
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        radial = np.linalg.norm(p - np.outer(p @ axis, axis), axis=1)
        rings = np.sin((radial * rng.uniform(40, 90) + 3.0 * _solid_noise(rng, p, 3.0)) * 2 * np.pi)
        t = 0.5 + 0.5 * rings
        return base * (0.78 + 0.3 * t[:, None]) * (0.95 + 0.1 * _solid_noise(rng, p, 25.0)[:, None])
    if kind == "brushed":
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        streak = sum(np.sin(p @ u * f * 2 * np.pi + rng.uniform(0, 6.3)) for f in rng.uniform(300, 900, size=4))
        return base * (0.93 + 0.035 * np.asarray(streak)[:, None])
    if kind == "speckle":
        return base * (0.96 + 0.06 * _solid_noise(rng, p, 80.0, 3)[:, None]) + 0.01
    if kind == "glass":
        return base * (0.9 + 0.1 * _solid_noise(rng, p, 5.0, 2)[:, None])
    return np.broadcast_to(base, p.shape).copy()


def _background(rng: np.random.Generator, h: int, w: int, setting: str) -> np.ndarray:
    """(H,W,3) float background: the setting's gradient, a soft floor line, and smooth low-frequency texture."""
    top, bottom = (np.asarray(c) for c in SETTINGS[setting])
    y = np.linspace(0.0, 1.0, h)[:, None, None]
    img = top * (1 - y) + bottom * y
    horizon, soft = rng.uniform(0.45, 0.8), rng.uniform(0.08, 0.2)
    t = np.clip((np.linspace(0, 1, h) - horizon) / soft + 0.5, 0, 1)
    floor = (t * t * (3 - 2 * t))[:, None, None]  # a soft floor line: the only sharp edges are the object's
    img = img * (1 - floor * rng.uniform(0.1, 0.4))
    low = rng.normal(size=(8, 8)).astype(np.float32)  # luminance texture (walls, floor), no colour noise
    img = img * (1.0 + 0.07 * cv2.resize(low, (w, h), interpolation=cv2.INTER_CUBIC))[..., None]
    return np.broadcast_to(img, (h, w, 3)).copy()


def _jitter(rng: np.random.Generator, img: np.ndarray) -> np.ndarray:
    """Photometric jitter: brightness, contrast, saturation, a small hue rotation, gamma."""
    img = img * rng.uniform(0.85, 1.15)
    mean = img.mean()
    img = (img - mean) * rng.uniform(0.85, 1.15) + mean
    grey = img.mean(axis=-1, keepdims=True)
    img = grey + (img - grey) * rng.uniform(0.75, 1.25)
    angle = np.radians(rng.uniform(-12, 12))
    # hue rotation about the grey axis (Rodrigues)
    k = np.ones(3) / np.sqrt(3)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    R = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
    img = img @ R.T
    return np.clip(img, 0.0, 1.0) ** rng.uniform(0.85, 1.2)


def generate_builtin(depth: np.ndarray, link_seg: np.ndarray, K: np.ndarray, link_class: np.ndarray,
                     category: str, seed: int) -> tuple[np.ndarray, str]:
    """One generated image (H,W,3) uint8 and its prompt.

    depth (H,W) metres (0 = background), link_seg (H,W) int16 (-1 = background, else a link index), K (3,3),
    link_class (L,) int: the GAPart class of each link (0 = body / not a part), the object's category, a seed."""
    rng = np.random.default_rng(seed)
    h, w = depth.shape
    fg = link_seg >= 0
    present = np.unique(link_seg[fg])
    prompt: PromptChoice = view_prompt(rng, category, link_seg, link_class)
    img = _background(rng, h, w, prompt.setting)
    if fg.any():
        pts = backproject(depth, K)
        normals = surface_normals(pts, fg)
        p = pts[fg]
        n = normals[fg]
        view = -p / np.linalg.norm(p, axis=1, keepdims=True)
        links = link_seg[fg]
        albedo = np.zeros((len(p), 3))
        spec = np.zeros(len(p))
        shine = np.ones(len(p))
        bases: dict[str, np.ndarray] = {}  # one colour per material word: same word, same colour in this image
        for link in present:
            m = links == link
            cls = int(link_class[link]) if 0 <= link < len(link_class) else 0
            word = prompt.parts.get(cls, prompt.body) if cls > 0 else prompt.body
            mat = MATERIALS[word]
            if word not in bases:
                colours = np.asarray(mat["colours"], dtype=np.float64)
                hh, ss, vv = colorsys.rgb_to_hsv(*colours[int(rng.integers(len(colours)))])
                bases[word] = np.array(colorsys.hsv_to_rgb((hh + rng.uniform(-0.02, 0.02)) % 1.0,
                                                           np.clip(ss * rng.uniform(0.85, 1.15), 0, 1),
                                                           np.clip(vv * rng.uniform(0.9, 1.1), 0, 1)))
            albedo[m] = _texture(rng, str(mat["texture"]), p[m], bases[word])
            spec[m] = float(mat["spec"])  # type: ignore[arg-type]
            shine[m] = float(mat["shine"])  # type: ignore[arg-type]
        colour = albedo * rng.uniform(0.15, 0.35)  # ambient
        for _ in range(int(rng.integers(1, 4))):
            d = rng.normal(size=3)
            d[1] = -abs(d[1]) - 0.3  # from above (camera y points down)
            d[2] = -abs(d[2]) - 0.2  # from the camera's side
            d /= np.linalg.norm(d)
            light = np.array(colorsys.hsv_to_rgb(rng.uniform(0.05, 0.15), rng.uniform(0, 0.25), 1.0))
            light *= rng.uniform(0.4, 0.9)
            lambert = np.clip(n @ d, 0, None)
            half = d + view
            half /= np.linalg.norm(half, axis=1, keepdims=True)
            highlight = np.clip(np.einsum("ij,ij->i", n, half), 0, None) ** shine * spec
            colour += (albedo * lambert[:, None] + highlight[:, None]) * light
        img[fg] = colour
    out = _jitter(rng, img)
    return (out * 255.0 + 0.5).astype(np.uint8), prompt.text
