"""2.5D first-person rendering of a floor plan by ray casting, vectorised over image columns.

A :class:`Scene` is a grid of solids (walls, door frames, furniture, doors, windows, stairs), each
with the height of its top, plus the room each cell belongs to, the doorway lintels and the
objects (COCO classes) placed in the rooms. :class:`Renderer` casts one ray per image column
through the grid (an exact grid traversal, evaluated for a block of cell crossings at a time),
shades walls, floor and ceiling with the palette and textures of the room they belong to, draws
the objects as depth-tested billboards, applies a lighting condition and sensor noise, and reports
which objects the camera sees. The same arguments give the same bytes.

Grids here are indexed ``[iy, ix]`` with ``iy`` growing with y (row 0 is the lowest y), unlike the
floor-plan image, whose row 0 is the top.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from vtslam_cli.core.simulation.world import (
    LIGHTING,
    Camera,
    Condition,
    Frame,
    Material,
    Projection,
    RoomLook,
    Scene,
    Shape,
    room_look,
)
from vtslam_cli.errors import ShapeError

__all__ = ["Renderer"]


_MATERIAL_RGB = {
    Material.FRAME: (0.30, 0.24, 0.20),
    Material.DOOR: (0.56, 0.38, 0.22),
    Material.STAIRS: (0.60, 0.60, 0.58),
    Material.PARTITION: (0.62, 0.70, 0.74),
}

@dataclasses.dataclass(frozen=True)
class _Hits:
    """Per column: the first tall solid, the first low solid and the first lintel before it."""

    t_tall: np.ndarray  # (W,) ray length in cells
    mat_tall: np.ndarray  # (W,) uint8
    xface_tall: np.ndarray  # (W,) bool: hit a face of constant x
    t_low: np.ndarray  # (W,) inf where none
    t_low_end: np.ndarray  # (W,) where the ray leaves that low solid (its back edge)
    mat_low: np.ndarray
    top_low: np.ndarray  # (W,) m
    t_lintel: np.ndarray  # (W,) inf where none


_CHUNKS = (48, 160, 512, 1024, 2048, 4096)


def _hash01(a: np.ndarray, b: np.ndarray | int, key: int) -> np.ndarray:
    """Pseudo-random values in [0, 1) from integer lattice coordinates (vectorised, deterministic)."""
    h = (np.asarray(a, np.int64) * 73856093) ^ (np.asarray(b, np.int64) * 19349663) ^ np.int64(key)
    h = (h ^ (h >> 13)) * 1274126177
    h = h ^ (h >> 16)
    return ((h & 0xFFFF).astype(np.float32)) / np.float32(65536.0)


_TEX_M = 0.025  # texel size (m) of the baked floor, ceiling and wall textures
_WALL_REPEAT = 384  # texels along a wall before its texture repeats (9.6 m)


class Renderer:
    """Renders frames of one scene with one camera and one lighting condition.

    Built once per sequence: it bakes the floor, ceiling and wall textures of every room (with the
    condition's colour response) into one texel table and precomputes the per-row and per-column
    geometry, so that :meth:`render` only casts rays and looks texels up. It holds no state that
    changes between frames.
    """

    def __init__(self, scene: Scene, camera: Camera, condition: Condition, *, seed: int = 0,
                 noise_scale: float = 1.0, max_range_m: float = 30.0, object_range_m: float = 7.0,
                 near_clip_m: float = 0.12) -> None:
        self.scene = scene
        self.camera = camera
        self.condition = Condition(condition)
        self.lighting = LIGHTING[self.condition]
        self.seed = int(seed)
        self.noise_scale = float(noise_scale)
        self.max_range_m = float(max_range_m)
        self.object_range_m = float(object_range_m)
        self.near_clip_m = float(near_clip_m)
        w, h = camera.width, camera.height
        f = camera.focal_y_px
        self._f = f  # vertical: rows
        self._fx = camera.focal_x_px  # horizontal: object widths
        self._cy = h / 2.0
        self._panoramic = camera.projection is Projection.PANORAMIC
        # (W,) angle of each column relative to the optical axis, positive to the left
        self._col_off = camera.column_angles_rad()
        # (W,) perpendicular depth / ray length: a panorama's rows project on a cylinder, by ray length
        self._cos_off = np.ones(w) if self._panoramic else np.cos(self._col_off)
        rows = np.arange(h) + 0.5
        self._rows = rows.astype(np.float32)[:, None]  # (H, 1)
        self._above = (self._cy - rows).astype(np.float32)[:, None]  # (H, 1) px above the horizon
        below = rows - self._cy
        with np.errstate(divide="ignore"):
            floor_d = np.where(below > 0.5, f * camera.height_m / below, np.inf)
            ceil_d = np.where(below < -0.5, f * (scene.wall_height_m - camera.height_m) / -below, np.inf)
        d_rows = np.minimum(np.where(np.isfinite(floor_d), floor_d, ceil_d), self.max_range_m)  # (H,)
        ray = d_rows[:, None] / self._cos_off[None, :]  # (H, W) along-ray distance to floor / ceiling
        self._fc_ray_t = (ray / _TEX_M).astype(np.float32)
        self._fc_light = self._light(ray)
        looks = (*scene.looks, room_look("", "default", self.seed))
        self._texels, self._tex_shape, self._floor_base, self._ceil_base, self._slot_base = self._bake(looks)
        self._row_base = np.where(np.isfinite(floor_d), self._floor_base, self._ceil_base).astype(np.int64)[:, None]
        self._n_looks = len(looks)
        self._face_slots, self._top_slots = self._slot_table()
        # a few frames of sensor noise (8-bit levels), shifted at random per frame
        noise_rng = np.random.default_rng([self.seed, list(Condition).index(self.condition), 101])
        sigma = self.lighting.noise_sigma * self.noise_scale
        self._noise = (noise_rng.standard_normal((4, h, w, 3)) * sigma).astype(np.float32) if sigma > 0 else None
        objects = scene.objects
        self._obj_xy = np.array([[o.x_m, o.y_m] for o in objects], float).reshape(-1, 2)
        self._obj_z = np.array([[o.z0_m, o.z1_m] for o in objects], float).reshape(-1, 2)
        self._obj_w = np.array([o.width_m for o in objects], float)
        self._obj_rgb = self._respond(np.array([o.rgb for o in objects], np.float32).reshape(-1, 3))
        self._obj_shape = [o.shape for o in objects]
        self._screen_rgb = self._respond(np.array([[0.18, 0.32, 0.55], [0.55, 0.30, 0.18]], np.float32))
        tall = (scene.material != Material.FREE) & (scene.top_m >= scene.wall_height_m - 1e-3)
        low = (scene.material != Material.FREE) & ~tall
        # (NY, NX) uint8 cell class: 0 free, 1 tall solid, 2 low solid, 3 lintel over free space
        cls = np.zeros(scene.material.shape, np.uint8)
        cls[scene.lintel & (scene.material == Material.FREE)] = 3
        cls[low] = 2
        cls[tall] = 1
        cls[[0, -1], :] = 1
        cls[:, [0, -1]] = 1
        self._cls = cls
        self._cls_flat = cls.ravel()

    # -- baking ---------------------------------------------------------------------------------
    def _respond(self, rgb: np.ndarray) -> np.ndarray:
        """The condition's colour response: gain, colour cast and contrast around mid-grey."""
        lighting = self.lighting
        out = np.asarray(rgb, np.float32) * (lighting.gain * np.asarray(lighting.cast, np.float32))
        return np.clip(0.45 + (out - 0.45) * lighting.contrast, 0.0, 1.0).astype(np.float32)

    def _bake(self, looks: tuple[RoomLook, ...]) -> tuple[np.ndarray, tuple[int, int, int, int], int, int,
                                                          np.ndarray]:
        """One (T, 3) uint8 texel table: floor map, ceiling map, then per look and material wall slots.

        Slots of look k: 4k wall, 4k+1 wall with a window, 4k+2 furniture face, 4k+3 furniture top;
        after the looks: frame, door, stairs, partition. Each slot is (V, U) texels.
        """
        scene = self.scene
        ny, nx = scene.room.shape
        up = max(1, round(scene.resolution_m / _TEX_M))
        nyt, nxt = ny * up, nx * up
        xs = (scene.origin_m[0] + (np.arange(nxt) + 0.5) * _TEX_M).astype(np.float32)
        ys = (scene.origin_m[1] + (np.arange(nyt) + 0.5) * _TEX_M).astype(np.float32)
        room = scene.room[np.minimum(np.arange(nyt) // up, ny - 1)][:, np.minimum(np.arange(nxt) // up, nx - 1)]
        room = room.astype(np.int64)  # (NYt, NXt); -1 → the default look, the last one
        floor, ceiling = self._floor_ceiling_maps(looks, xs, ys, room)
        v_texels = math.ceil(scene.wall_height_m / _TEX_M)
        u = (np.arange(_WALL_REPEAT) + 0.5) * _TEX_M
        v = (np.arange(v_texels) + 0.5) * _TEX_M
        slots = []
        for look in looks:
            wall = self._wall_texture(look, u, v)
            slots += [wall, self._window_texture(wall, u, v), self._furniture_texture(look, v, top=False),
                      self._furniture_texture(look, v, top=True)]
        for material in (Material.FRAME, Material.DOOR, Material.STAIRS, Material.PARTITION):
            slots.append(self._material_texture(material, u, v))
        tables = [floor.reshape(-1, 3), ceiling.reshape(-1, 3), *(s.reshape(-1, 3) for s in slots)]
        texels = (np.concatenate(tables) * 255.0 + 0.5).astype(np.uint8)
        floor_base, ceil_base = 0, nyt * nxt
        slot_size = v_texels * _WALL_REPEAT
        slot_base = 2 * nyt * nxt + slot_size * np.arange(len(slots), dtype=np.int64)
        return texels, (nyt, nxt, v_texels, _WALL_REPEAT), floor_base, ceil_base, slot_base

    def _floor_ceiling_maps(self, looks: tuple[RoomLook, ...], xs: np.ndarray, ys: np.ndarray,
                            room: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(NYt, NXt, 3) floor and ceiling colours: each room's palette and pattern."""
        floor_rgb = self._respond(np.array([lk.floor_rgb for lk in looks], np.float32))[room]
        ceil_rgb = self._respond(np.array([lk.ceiling_rgb for lk in looks], np.float32))[room]
        period = np.array([lk.period_m for lk in looks], np.float32)[room]
        pattern = np.array([lk.floor_pattern for lk in looks], np.int8)[room]
        wx, wy = xs[None, :], ys[:, None]
        gx, gy = wx / period, wy / period
        seam = ((gx - np.floor(gx)) < 0.04) | ((gy - np.floor(gy)) < 0.04)
        tiles = np.where(seam, 0.72, 1.0)
        checker = np.where(((np.floor(gx) + np.floor(gy)) % 2) == 0, 1.0, 0.78)
        plank_row = np.floor(wy / 0.16)
        plank = 0.86 + 0.22 * _hash01(plank_row, np.floor(wx / 1.1 + 0.5 * (plank_row % 2)), 7)
        carpet = 0.9 + 0.18 * _hash01(np.floor(wx / 0.05), np.floor(wy / 0.05), 3)
        tex = np.select([pattern == 1, pattern == 2, pattern == 3], [tiles, plank, checker * tiles], carpet)
        floor = np.clip(floor_rgb * tex[..., None], 0.0, 1.0)
        # ceiling: 0.6 m tiles and a lamp every 2.4 m (lit brighter at night, when it is the light)
        cx, cy = wx / 0.6, wy / 0.6
        ceil_seam = ((cx - np.floor(cx)) < 0.05) | ((cy - np.floor(cy)) < 0.05)
        lx, ly = np.mod(wx, 2.4), np.mod(wy, 2.4)
        lamp = (lx > 0.9) & (lx < 1.5) & (ly > 1.05) & (ly < 1.35)
        ceiling = ceil_rgb * np.where(ceil_seam, 0.85, 1.0)[..., None]
        lamp_rgb = np.clip(np.array([1.0, 0.97, 0.9], np.float32) * (0.75 + 0.35 * self.lighting.lamps), 0, 1)
        ceiling = np.where(lamp[..., None], lamp_rgb, ceiling)
        return floor.astype(np.float32), np.clip(ceiling, 0.0, 1.0).astype(np.float32)

    def _wall_texture(self, look: RoomLook, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(V, U, 3) wall of a room: palette, pattern, skirting board and pictures."""
        g = u / look.period_m
        bay = np.floor(g)
        frac = (g - bay)[None, :]
        vv = v[:, None]
        tex = np.ones((len(v), len(u)), np.float32)
        if look.wall_pattern == 1:
            tex = np.where(frac < 0.03, 0.8, tex)
        elif look.wall_pattern == 2:
            tex = np.where(vv < 1.0, 0.82, tex)
            tex = np.where(np.abs(vv - 1.0) < 0.03, 0.6, tex)
        elif look.wall_pattern == 3:
            tiled = (vv < 1.6) & ((((u / 0.2) % 1.0)[None, :] < 0.08) | ((vv / 0.2) % 1.0 < 0.08))
            tex = np.where(tiled, 0.8, tex)
        tex = np.where(vv < 0.1, 0.55, tex)  # skirting board
        rgb = self._respond(np.asarray(look.wall_rgb, np.float32)) * tex[..., None]
        chance = _hash01(bay, look.key, 11)
        picture = ((chance < look.poster_rate)[None, :] & (frac > 0.25) & (frac < 0.75) & (vv > 1.2)
                   & (vv < (1.75 + 0.15 * _hash01(bay, look.key, 13))[None, :]))
        tint = 0.55 + 0.6 * _hash01(bay, look.key, 17)
        pic_rgb = self._respond(np.asarray(look.accent_rgb, np.float32)[None, :] * tint[:, None])  # (U, 3)
        rgb = np.where(picture[..., None], pic_rgb[None, :, :], rgb)
        return np.clip(rgb, 0.0, 1.0).astype(np.float32)

    def _window_texture(self, wall: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(V, U, 3) the wall with glass between 0.9 and 2.2 m, mullions every bay."""
        frac = (u / 1.2) % 1.0
        glass = (v[:, None] > 0.9) & (v[:, None] < 2.2)
        mullion = (frac < 0.05)[None, :] | (np.abs(v[:, None] - 1.55) < 0.03)
        frame = self._respond(np.asarray(_MATERIAL_RGB[Material.FRAME], np.float32))
        pane = np.where(mullion[..., None], frame, np.asarray(self.lighting.window_rgb, np.float32))
        return np.where(glass[..., None], pane, wall).astype(np.float32)

    def _furniture_texture(self, look: RoomLook, v: np.ndarray, *, top: bool) -> np.ndarray:
        """(V, U, 3) furniture of a room: its colour, a dark plinth; lighter for the top surface."""
        base = self._respond(np.asarray(look.furniture_rgb, np.float32))
        shade = np.full(len(v), 1.15 if top else 1.0, np.float32)
        if not top:
            shade = np.where(v < 0.08, 0.7, shade)
        tex = np.clip(base[None, :] * shade[:, None], 0.0, 1.0)
        return np.broadcast_to(tex[:, None, :], (len(v), _WALL_REPEAT, 3)).astype(np.float32)

    def _material_texture(self, material: Material, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """(V, U, 3) frames, doors (panels), stairs (steps) and partitions."""
        base = self._respond(np.asarray(_MATERIAL_RGB[material], np.float32))
        vv = np.broadcast_to(v[:, None], (len(v), len(u)))
        tex = np.ones(vv.shape, np.float32)
        if material == Material.DOOR:
            tex = np.where((np.abs(vv - 1.0) < 0.02) | (vv > 1.95), 0.75, tex)
        elif material == Material.STAIRS:
            tex = np.where(((vv / 0.17) % 1.0) < 0.2, 0.7, tex)
        elif material == Material.PARTITION:
            tex = np.where(vv < 0.15, 0.8, tex)  # a darker foot
        return np.clip(base[None, None, :] * tex[..., None], 0.0, 1.0).astype(np.float32)

    def _slot_table(self) -> tuple[np.ndarray, np.ndarray]:
        """(len(Material), looks) texel base of each surface: its face and, for furniture, its top."""
        n = self._n_looks
        face = np.zeros((len(Material), n), np.int64)
        looks = np.arange(n)
        for material in Material:
            slot = 4 * looks + (2 if material == Material.FURNITURE else 1 if material == Material.WINDOW else 0)
            extra = {Material.FRAME: 0, Material.DOOR: 1, Material.STAIRS: 2, Material.PARTITION: 3}
            if material in extra:
                slot = np.full(n, 4 * n + extra[material])
            face[material] = self._slot_base[slot]
        top = face.copy()
        top[Material.FURNITURE] = self._slot_base[4 * looks + 3]
        return face, top

    def _slot(self, material: np.ndarray, look: np.ndarray, *, top: bool = False) -> np.ndarray:
        """Texel slot base of each column's surface (W,) from its material and room look (−1: default)."""
        table = self._top_slots if top else self._face_slots
        return table[material, np.where(look < 0, self._n_looks - 1, look)]

    # -- ray casting -------------------------------------------------------------------------
    @staticmethod
    def _crossings(px: float, py: float, dx: np.ndarray, dy: np.ndarray, t0: float,
                   t1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """Cells entered where the rays cross grid lines at ray length t in [t0, t1).

        Returns (t (R, 2K), ix (R, 2K), iy (R, 2K), K): the first K columns cross lines of constant
        x, the next K lines of constant y; crossings outside the window have t = inf. The k-th line
        of an axis lies ``c0 + k`` cells away along it, at ``t = (c0 + k) / |d|``.
        """
        p0 = np.array([px, py])
        base = np.floor(p0)
        d = np.stack([dx, dy], axis=1)  # (R, 2)
        pos = d > 0
        adp = np.abs(d)
        c0 = np.where(pos, base + 1 - p0, p0 - base)  # (R, 2) cells to the first line
        size = math.ceil(t1 - t0) + 1
        with np.errstate(divide="ignore", invalid="ignore"):
            k0 = np.maximum(0.0, np.ceil(t0 * adp - c0))
            k = k0[..., None] + np.arange(size, dtype=float)  # (R, 2, K)
            t = (c0[..., None] + k) / adp[..., None]
        t[t >= t1] = np.inf
        cell_p = base[None, :, None] + np.where(pos, 1.0, -1.0)[..., None] * (k + 1.0)  # along the axis
        cell_q = np.floor(p0[::-1][None, :, None] + np.minimum(t, t1) * d[:, ::-1, None])  # across it
        r = len(dx)
        ix = np.concatenate([cell_p[:, 0], cell_q[:, 1]], axis=1).astype(np.int64)
        iy = np.concatenate([cell_q[:, 0], cell_p[:, 1]], axis=1).astype(np.int64)
        return t.reshape(r, 2 * size), ix, iy, size

    def _cast(self, px: float, py: float, dx: np.ndarray, dy: np.ndarray) -> _Hits:
        """Exact grid traversal of rays from (px, py) (cells) along (dx, dy) (unit), W rays at once.

        Both families of grid lines are crossed window by window of ray length, so the first solid
        cell entered in a window is the first solid cell along the ray. The grid's border is solid,
        so rays that leave it stop there.
        """
        w = len(dx)
        ny, nx = self._cls.shape
        max_t = self.max_range_m / self.scene.resolution_m
        near_t = self.near_clip_m / self.scene.resolution_m
        t_tall = np.full(w, max_t)
        mat_tall = np.full(w, Material.WALL, np.uint8)
        xface = np.zeros(w, bool)
        t_low = np.full(w, np.inf)
        t_low_end = np.full(w, np.inf)
        mat_low = np.zeros(w, np.uint8)
        top_low = np.zeros(w, float)
        t_lintel = np.full(w, np.inf)
        todo = np.arange(w)
        t0 = 0.0
        for size in _CHUNKS:
            if todo.size == 0 or t0 >= max_t:
                break
            t1 = min(t0 + size, max_t + 1.0)
            t, ix, iy, nkx = self._crossings(px, py, dx[todo], dy[todo], t0, t1)
            np.clip(ix, 0, nx - 1, out=ix)
            np.clip(iy, 0, ny - 1, out=iy)
            cls = np.take(self._cls_flat, iy * nx + ix)
            if t0 < near_t:
                cls[t < near_t] = 0
            t0 = t1
            rows = np.arange(len(todo))
            # first tall solid
            t_t = np.where(cls == 1, t, np.inf)
            j = np.argmin(t_t, axis=1)
            hit_t = t_t[rows, j]
            found = np.isfinite(hit_t)
            # low solids and lintels that lie before the tall hit (or before the end of this chunk)
            limit = np.where(found, hit_t, np.inf)
            for code in (2, 3):
                t_c = np.where((cls == code) & (t < limit[:, None]), t, np.inf)
                jc = np.argmin(t_c, axis=1)
                tc = t_c[rows, jc]
                target = t_low if code == 2 else t_lintel
                new = np.isfinite(tc) & ~np.isfinite(target[todo])
                if np.any(new):
                    sel = todo[new]
                    target[sel] = tc[new]
                    if code == 2:
                        after = np.where((cls[new] != 2) & (t[new] > tc[new, None]), t[new], np.inf).min(axis=1)
                        t_low_end[sel] = np.where(np.isfinite(after), after, tc[new] + 0.3 / self.scene.resolution_m)
                        cx, cy = ix[rows[new], jc[new]], iy[rows[new], jc[new]]
                        mat_low[sel] = self.scene.material[cy, cx]
                        top_low[sel] = self.scene.top_m[cy, cx]
            if np.any(found):
                sel = todo[found]
                jf = j[found]
                t_tall[sel] = hit_t[found]
                xface[sel] = jf < nkx
                mat_tall[sel] = self.scene.material[iy[rows[found], jf], ix[rows[found], jf]]
            todo = todo[~found]
        return _Hits(t_tall, mat_tall, xface, t_low, t_low_end, mat_low, top_low, t_lintel)

    def _objects(self, x: float, y: float, theta: float) -> list[tuple[int, float, float]]:
        """Objects in range and in view: (index, depth m, column of centre px), far to near.

        Depth is perpendicular for a perspective camera and the distance for a panorama, whose
        objects straddling the image's left/right seam are listed twice (at u and u ± W).
        """
        if not len(self._obj_xy):
            return []
        rel = self._obj_xy - np.array([x, y])
        c, s = math.cos(theta), math.sin(theta)
        fwd = rel[:, 0] * c + rel[:, 1] * s
        left = -rel[:, 0] * s + rel[:, 1] * c
        w = self.camera.width
        dist = np.hypot(fwd, left)
        if self._panoramic:
            return self._panorama_objects(fwd, left, dist)
        keep = np.flatnonzero((fwd > 0.25) & (dist <= self.object_range_m))
        out = []
        for i in keep:
            u = w / 2.0 - self._f * left[i] / fwd[i]
            half = self._f * self._obj_w[i] / 2.0 / fwd[i]
            if u + half < 0 or u - half > w:
                continue
            out.append((int(i), float(fwd[i]), float(u)))
        out.sort(key=lambda item: -item[1])  # far to near
        return out

    def _panorama_objects(self, fwd: np.ndarray, left: np.ndarray,
                          dist: np.ndarray) -> list[tuple[int, float, float]]:
        """:meth:`_objects` of a panorama from camera-frame offsets (N,) and distances (N,) (m)."""
        w = self.camera.width
        out = []
        for i in np.flatnonzero((dist > 0.25) & (dist <= self.object_range_m)):
            u = w * (0.5 - math.atan2(left[i], fwd[i]) / (2.0 * math.pi))  # in [0, W]
            half = self._fx * self._obj_w[i] / 2.0 / dist[i]
            out.append((int(i), float(dist[i]), float(u)))
            if u - half < 0:
                out.append((int(i), float(dist[i]), float(u + w)))
            if u + half > w:
                out.append((int(i), float(dist[i]), float(u - w)))
        out.sort(key=lambda item: -item[1])  # far to near
        return out

    # -- shading helpers -----------------------------------------------------------------------
    def _room_at(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Look index of the cell under each point (−1 where outside every room)."""
        scene = self.scene
        ny, nx = scene.room.shape
        ix = np.clip(((x_m - scene.origin_m[0]) / scene.resolution_m).astype(np.int64), 0, nx - 1)
        iy = np.clip(((y_m - scene.origin_m[1]) / scene.resolution_m).astype(np.int64), 0, ny - 1)
        return scene.room[iy, ix].astype(np.int64)

    def _light(self, dist_m: np.ndarray | float) -> np.ndarray:
        """Brightness from distance: nearby surfaces are lit, far ones fade."""
        return (0.45 + 0.55 * np.exp(-np.asarray(dist_m, np.float32) / self.lighting.falloff_m)).astype(np.float32)

    def _surface(self, index: np.ndarray, bright: np.ndarray, on: np.ndarray, slot: np.ndarray,
                 u_m: np.ndarray, d_m: np.ndarray, light: np.ndarray) -> None:
        """Paint a vertical surface seen at perpendicular distance ``d_m`` (W,) where ``on`` (H, W)."""
        _, _, v_texels, u_texels = self._tex_shape
        ui = np.mod(np.floor(u_m / _TEX_M), u_texels).astype(np.int64)  # (W,)
        scale = (d_m / (self._f * _TEX_M)).astype(np.float32)  # texels of height per pixel row
        vi = (self.camera.height_m / _TEX_M + self._above * scale[None, :]).astype(np.int64)
        np.clip(vi, 0, v_texels - 1, out=vi)
        np.copyto(index, (slot + ui)[None, :] + vi * u_texels, where=on)
        np.copyto(bright, np.broadcast_to(light[None, :], on.shape), where=on)

    # -- the frame ------------------------------------------------------------------------------
    def depths(self, pose_map: np.ndarray | tuple[float, float, float]) -> np.ndarray:
        """(W,) perpendicular distance (m) from the camera at ``pose_map`` to the first tall solid per column."""
        x, y, theta = (float(v) for v in np.asarray(pose_map, float).reshape(3))
        res = self.scene.resolution_m
        ang = theta + self._col_off
        hits = self._cast((x - self.scene.origin_m[0]) / res, (y - self.scene.origin_m[1]) / res,
                          np.cos(ang), np.sin(ang))
        return hits.t_tall * res * self._cos_off

    def render(self, pose_map: np.ndarray | tuple[float, float, float], frame_index: int = 0) -> Frame:
        """Render the view from ``pose_map`` (x_m, y_m, theta_rad in the floor-plan frame).

        ``frame_index`` seeds the sensor noise, so a sequence is reproducible frame by frame.
        """
        x, y, theta = (float(v) for v in np.asarray(pose_map, float).reshape(3))
        if not all(math.isfinite(v) for v in (x, y, theta)):
            raise ShapeError(f"pose must be finite, got {(x, y, theta)}")
        scene, cam = self.scene, self.camera
        res = scene.resolution_m
        f, cy = self._f, self._cy
        ang = theta + self._col_off
        dirx, diry = np.cos(ang), np.sin(ang)
        hits = self._cast((x - scene.origin_m[0]) / res, (y - scene.origin_m[1]) / res, dirx, diry)
        rows = self._rows

        # floor and ceiling: texel of the point each pixel sees
        nyt, nxt, _, _ = self._tex_shape
        tx = ((x - scene.origin_m[0]) / _TEX_M + self._fc_ray_t * dirx[None, :].astype(np.float32)).astype(np.int64)
        ty = ((y - scene.origin_m[1]) / _TEX_M + self._fc_ray_t * diry[None, :].astype(np.float32)).astype(np.int64)
        np.clip(tx, 0, nxt - 1, out=tx)
        np.clip(ty, 0, nyt - 1, out=ty)
        index = self._row_base + ty * nxt + tx  # (H, W) texel of each pixel
        bright = self._fc_light.copy()  # (H, W)

        # back wall: the first tall solid
        t_m = hits.t_tall * res
        d_tall = np.maximum(t_m * self._cos_off, 1e-3)  # (W,) perpendicular distance
        hx, hy = x + t_m * dirx, y + t_m * diry
        u_m = np.where(hits.xface_tall, hy, hx)  # along-wall coordinate
        back = 0.6 * res
        look = self._room_at(hx - back * dirx, hy - back * diry)  # the room the face looks into
        top_row = cy - f * (scene.wall_height_m - cam.height_m) / d_tall
        bottom_row = cy + f * cam.height_m / d_tall
        on_wall = (rows >= top_row[None, :]) & (rows < bottom_row[None, :])
        shade = np.where(hits.xface_tall, 0.84, 1.0).astype(np.float32)  # faces of constant x are darker
        self._surface(index, bright, on_wall, self._slot(hits.mat_tall, look), u_m, d_tall,
                      self._light(d_tall) * shade)
        window = None
        if (hits.mat_tall == Material.WINDOW).any():
            v_m = cam.height_m + self._above * (d_tall / f)[None, :]
            window = on_wall & (hits.mat_tall == Material.WINDOW)[None, :] & (v_m > 0.9) & (v_m < 2.2)

        # lintel above a doorway
        has_lintel = np.isfinite(hits.t_lintel)
        if has_lintel.any():
            t_l = np.where(has_lintel, hits.t_lintel, 1.0) * res
            d_l = np.maximum(t_l * self._cos_off, 1e-3)
            top_l = cy - f * (scene.wall_height_m - cam.height_m) / d_l
            bot_l = cy - f * (scene.door_height_m - cam.height_m) / d_l
            on_l = (rows >= top_l[None, :]) & (rows < bot_l[None, :]) & has_lintel[None, :]
            frame_slot = self._slot(np.full(len(d_l), Material.FRAME, np.uint8), look)
            self._surface(index, bright, on_l, frame_slot, x + t_l * dirx + y + t_l * diry, d_l, self._light(d_l))
            if window is not None:
                window &= ~on_l

        # low solid in front: furniture, open doors, partitions
        d_low = np.full(len(d_tall), np.inf)
        top_low_row = np.full(len(d_tall), np.inf)
        has_low = np.isfinite(hits.t_low)
        if has_low.any():
            t_l = np.where(has_low, hits.t_low, 1.0) * res
            d_front = np.maximum(t_l * self._cos_off, 1e-3)
            d_low = np.where(has_low, d_front, np.inf)
            lx, ly = x + t_l * dirx, y + t_l * diry
            look_l = self._room_at(lx, ly)
            top_low_row = np.where(has_low, cy - f * (hits.top_low - cam.height_m) / d_front, np.inf)
            bot_low_row = cy + f * cam.height_m / d_front
            light_l = self._light(d_front)
            # the top of a solid below the eye shows between its front and back edges
            d_end = np.maximum(np.where(np.isfinite(hits.t_low_end), hits.t_low_end * res, t_l) * self._cos_off,
                               d_front)
            top_back_row = cy - f * (hits.top_low - cam.height_m) / d_end
            on_top = ((rows >= top_back_row[None, :]) & (rows < top_low_row[None, :])
                      & (has_low & (hits.top_low < cam.height_m))[None, :])
            self._surface(index, bright, on_top, self._slot(hits.mat_low, look_l, top=True), lx + ly, d_front,
                          light_l)
            on_low = (rows >= top_low_row[None, :]) & (rows < bot_low_row[None, :]) & has_low[None, :]
            self._surface(index, bright, on_low, self._slot(hits.mat_low, look_l), lx + ly, d_front, light_l)
            if window is not None:
                window &= ~(on_low | on_top)

        image = self._texels[index].astype(np.float32)  # (H, W, 3)
        image *= (bright * np.float32(1.0 / 255.0))[..., None]

        # objects, far to near, occluded by the walls and low solids in front of them
        area: dict[int, float] = {}
        for index_obj, depth, u in self._objects(x, y, theta):
            shown = self._draw_object(image, index_obj, depth, u, d_tall, d_low, top_low_row)
            if shown > 0:
                area[index_obj] = area.get(index_obj, 0.0) + shown
        visible = tuple(sorted(area))
        return Frame(self._finish(image, window, frame_index), visible, tuple(area[i] for i in visible))

    def _draw_object(self, image: np.ndarray, index: int, depth: float, u: float, d_tall: np.ndarray,
                     d_low: np.ndarray, top_low_row: np.ndarray) -> float:
        """Draw object ``index`` into ``image`` (in place, a private buffer).

        Returns the share of the image covered by the bounding box of its drawn pixels when enough of it
        shows to be recognised, else 0.
        """
        cam, f, cy = self.camera, self._f, self._cy
        w, h = cam.width, cam.height
        half = self._fx * self._obj_w[index] / 2.0 / depth
        c0, c1 = max(0, math.floor(u - half)), min(w, math.ceil(u + half))
        z0, z1 = self._obj_z[index]
        r0 = max(0, math.floor(cy - f * (z1 - cam.height_m) / depth))
        r1 = min(h, math.ceil(cy - f * (z0 - cam.height_m) / depth))
        if c1 - c0 < 1 or r1 - r0 < 1:
            return 0.0
        cols = slice(c0, c1)
        open_cols = d_tall[cols] > depth + 0.05  # (C,)
        if not open_cols.any():
            return 0.0
        rows = np.arange(r0, r1, dtype=np.float32)[:, None] + 0.5  # (R, 1)
        blocked = (d_low[cols] < depth - 0.05)[None, :] & (rows >= top_low_row[cols][None, :])
        mask = open_cols[None, :] & ~blocked  # (R, C)
        # shape in normalised object coordinates: a across [-1, 1], b from top 0 to bottom 1
        a = ((np.arange(c0, c1) + 0.5 - u) / max(half, 1e-6))[None, :]
        b = (rows - (cy - f * (z1 - cam.height_m) / depth)) / max(f * (z1 - z0) / depth, 1e-6)
        shape = self._obj_shape[index]
        rgb = self._obj_rgb[index]
        colour = np.broadcast_to(rgb, (*mask.shape, 3)).astype(np.float32)
        if shape == Shape.SCREEN:
            inner = (np.abs(a) < 0.86) & (b > 0.1) & (b < 0.78)
            stand = (np.abs(a) < 0.12) & (b >= 0.78)
            mask &= inner | stand | ((b <= 0.78) & (np.abs(a) <= 1.0))
            colour = np.where(inner[..., None], self._screen_rgb[0], colour * 0.35)
        elif shape == Shape.PLANT:
            leaves = (a**2 / 1.0 + ((b - 0.35) / 0.38) ** 2) < 1.0
            pot = (b > 0.7) & (np.abs(a) < 0.5)
            mask &= leaves | pot
            colour = np.where(pot[..., None], self._screen_rgb[1], colour)
        elif shape == Shape.ROUND:
            mask &= (a**2 + ((b - 0.5) / 0.5) ** 2) < 1.0
        elif shape == Shape.CHAIR:
            back = (b < 0.5) & (np.abs(a) < 0.75)
            seat = (b >= 0.5) & (b < 0.62)
            legs = (b >= 0.62) & ((np.abs(np.abs(a) - 0.7) < 0.1) | (np.abs(a) < 0.08))
            mask &= back | seat | legs
        else:  # BOX: a darker outline and a lighter top edge
            edge = (np.abs(a) > 0.9) | (b > 0.94)
            colour = np.where(edge[..., None], colour * 0.7, colour)
            colour = np.where((b < 0.06)[..., None], np.minimum(colour * 1.25, 1.0), colour)
        if not mask.any():
            return 0.0
        light = float(self._light(depth))
        region = image[r0:r1, cols]
        image[r0:r1, cols] = np.where(mask[..., None], colour * light, region)
        shown_cols = mask.any(axis=0)
        if int(np.count_nonzero(shown_cols)) < max(1, int(0.2 * (c1 - c0))):
            return 0.0
        shown_rows = np.flatnonzero(mask.any(axis=1))
        shown_cols = np.flatnonzero(shown_cols)
        box = (shown_rows[-1] - shown_rows[0] + 1) * (shown_cols[-1] - shown_cols[0] + 1)
        return float(box) / float(w * h)

    def _finish(self, image: np.ndarray, window: np.ndarray | None, frame_index: int) -> np.ndarray:
        """Window glare, then sensor noise; → (H, W, 3) uint8."""
        lighting = self.lighting
        if lighting.glare > 0 and window is not None and window.any():
            glare = _box_blur(window.astype(np.float32), max(2, self.camera.width // 16))
            image += (lighting.glare * glare)[..., None] * np.asarray(lighting.window_rgb, np.float32)
        image *= 255.0
        if self._noise is not None:
            rng = np.random.default_rng([self.seed, int(frame_index), list(Condition).index(self.condition)])
            k, dy, dx = (int(v) for v in rng.integers(0, (4, self.camera.height, self.camera.width)))
            image += np.roll(self._noise[k], (dy, dx), axis=(0, 1))
        image += 0.5
        np.clip(image, 0.0, 255.0, out=image)
        return image.astype(np.uint8)


def _box_blur(mask: np.ndarray, radius: int) -> np.ndarray:
    """Separable box blur of a (H, W) float image with edge clamping (cumulative sums)."""
    out = mask
    for axis in (0, 1):
        pad = [(0, 0), (0, 0)]
        pad[axis] = (radius + 1, radius)
        padded = np.pad(out, pad, mode="edge")
        csum = np.cumsum(padded, axis=axis, dtype=np.float32)
        n = out.shape[axis]
        hi = np.take(csum, np.arange(2 * radius + 1, 2 * radius + 1 + n), axis=axis)
        lo = np.take(csum, np.arange(0, n), axis=axis)
        out = (hi - lo) / np.float32(2 * radius + 1)
    return out
