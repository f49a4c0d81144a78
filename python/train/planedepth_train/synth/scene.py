"""Procedural street scene of one drive: road cross-section and a list of axis-aligned boxes.

Everything is in the world frame (X along the road, Y left, Z up). The ground is analytic
(road at Z = 0 between the kerbs |Y| < road_half, raised sidewalk and terrain at Z = kerb_h
outside, vertical kerb faces at |Y| = road_half); all other objects are boxes (buildings,
walls, hedges, tree trunks and crowns, poles, car bodies and cabins).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .config import SynthConfig
from .rig import Trajectory

# class ids written to class_id/ PNGs
SKY, ROAD, LANE, SIDEWALK, KERB, TERRAIN = 0, 1, 2, 3, 4, 5
BUILDING, WALL, VEGETATION, TRUNK, POLE, CAR, MOVING_CAR = 6, 7, 8, 9, 10, 11, 12
CLASS_NAMES = [
    "sky",
    "road",
    "lane_marking",
    "sidewalk",
    "kerb",
    "terrain",
    "building",
    "wall",
    "vegetation",
    "trunk",
    "pole",
    "car",
    "moving_car",
]
# box surface styles used by shading
PLASTER, BRICK, CONCRETE, LEAVES, BARK, METAL, PAINT, GLASS = range(8)

_FACADE = np.array(
    [
        [0.82, 0.76, 0.64],
        [0.9, 0.88, 0.82],
        [0.85, 0.8, 0.55],
        [0.7, 0.7, 0.7],
        [0.8, 0.66, 0.6],
        [0.65, 0.72, 0.75],
        [0.92, 0.85, 0.7],
    ]
)
_BRICK = np.array([[0.55, 0.25, 0.18], [0.62, 0.35, 0.25], [0.48, 0.3, 0.25], [0.7, 0.55, 0.4]])
_CARS = np.array(
    [
        [0.9, 0.9, 0.9],
        [0.6, 0.62, 0.65],
        [0.12, 0.12, 0.13],
        [0.15, 0.2, 0.4],
        [0.6, 0.1, 0.08],
        [0.35, 0.35, 0.37],
        [0.75, 0.75, 0.7],
        [0.2, 0.3, 0.25],
    ]
)


@dataclass
class Road:
    """Cross-section of the street."""

    half_width: float
    lane_width: float
    kerb_height: float
    sidewalk_width: float
    centre_line: bool
    edge_lines: bool
    dash: float
    gap: float


@dataclass
class Scene:
    """One drive's world: road, boxes with shading attributes and their motion."""

    road: Road
    traj: Trajectory
    bmin: np.ndarray  # (N, 3) float64 at t = 0 (followers: relative to the ego x)
    bmax: np.ndarray
    cls: np.ndarray  # (N,) uint8 class id
    style: np.ndarray  # (N,) uint8 shading style
    color: np.ndarray  # (N, 3) float32 albedo
    tex_off: np.ndarray  # (N, 2) float32 texture offsets (m)
    windows: np.ndarray  # (N, 5) float32: spacing, floor height, width, height, sill (0 = none)
    vx: np.ndarray  # (N,) float64 velocity along X (m/s)
    follow: np.ndarray  # (N,) bool: x is relative to the ego position
    light: dict[str, Any]  # arrays and numpy scalars

    def boxes_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(bmin, bmax) of every box at time t (s)."""
        lead = self.traj.x_at(t) + 2.0 * np.sin(0.15 * t)
        dx = self.vx * t + np.where(self.follow, lead, 0.0)
        shift = np.zeros_like(self.bmin)
        shift[:, 0] = dx
        return self.bmin + shift, self.bmax + shift


class _Boxes:
    """Accumulates boxes and their attributes."""

    def __init__(self, rng: np.random.Generator):
        self.rng = rng
        self.rows: list[tuple] = []

    def add(self, lo, hi, cls, style, color, windows=(0, 0, 0, 0, 0), vx=0.0, follow=False):
        jitter = self.rng.uniform(0.9, 1.08, 3)
        off = self.rng.uniform(0, 500, 2)
        self.rows.append((lo, hi, cls, style, np.clip(np.asarray(color) * jitter, 0, 1), off, windows, vx, follow))

    def car(self, x0, yc, heading, vx=0.0, follow=False, cls=CAR):
        r = self.rng
        length, width = r.uniform(3.8, 4.8), r.uniform(1.65, 1.85)
        body_top = r.uniform(0.85, 1.05)
        colour = _CARS[r.integers(len(_CARS))]
        lo, hi = (x0, yc - width / 2, 0.12), (x0 + length, yc + width / 2, body_top)
        self.add(lo, hi, cls, PAINT, colour, vx=vx, follow=follow)
        cab = r.uniform(0.42, 0.55) * length
        front = r.uniform(0.18, 0.28) * length
        cx0 = x0 + (front if heading > 0 else length - front - cab)
        top = body_top + r.uniform(0.4, 0.55)
        self.add(
            (cx0, yc - width / 2 + 0.08, body_top),
            (cx0 + cab, yc + width / 2 - 0.08, top),
            cls,
            GLASS,
            colour * 0.12 + 0.06,
            vx=vx,
            follow=follow,
        )
        return length

    def arrays(self) -> dict[str, np.ndarray]:
        cols = list(zip(*self.rows))
        return {
            "bmin": np.array(cols[0], np.float64),
            "bmax": np.array(cols[1], np.float64),
            "cls": np.array(cols[2], np.uint8),
            "style": np.array(cols[3], np.uint8),
            "color": np.array(cols[4], np.float32),
            "tex_off": np.array(cols[5], np.float32),
            "windows": np.array(cols[6], np.float32),
            "vx": np.array(cols[7], np.float64),
            "follow": np.array(cols[8], bool),
        }


def _facade_row(b: _Boxes, side: int, y_front: float, x0: float, x1: float, back: bool) -> None:
    """Buildings (with gaps holding walls, hedges or a view to a back row) along one side."""
    r = b.rng
    x = x0
    while x < x1:
        length = r.uniform(8, 30)
        if not back and r.random() < 0.25:  # a gap: wall, hedge or open, with a back row behind
            gap = r.uniform(4, 12)
            kind = r.random()
            y_edge = y_front - side * r.uniform(0.0, 0.3)
            ys = sorted((y_edge, y_edge + side * r.uniform(0.3, 0.8)))
            if kind < 0.35:
                b.add(
                    (x, ys[0], 0.0),
                    (x + gap, ys[1], r.uniform(0.8, 2.2)),
                    WALL,
                    [BRICK, CONCRETE][r.integers(2)],
                    [_BRICK[0], [0.7, 0.7, 0.68]][r.integers(2)],
                )
            elif kind < 0.7:
                ys = sorted((y_edge, y_edge + side * r.uniform(0.8, 1.5)))
                b.add((x, ys[0], 0.0), (x + gap, ys[1], r.uniform(1.0, 2.2)), VEGETATION, LEAVES, [0.2, 0.38, 0.12])
            _facade_row(b, side, y_front + side * r.uniform(12, 20), x - 5, x + gap + 5, back=True)
            x += gap
            continue
        height = r.uniform(6.5, 18.0) if not back else r.uniform(8, 22)
        setback = r.uniform(0.0, 3.0)
        y_near = y_front + side * setback
        ys = sorted((y_near, y_near + side * 12.0))
        brick = r.random() < 0.35
        colour = _BRICK[r.integers(len(_BRICK))] if brick else _FACADE[r.integers(len(_FACADE))]
        win = (
            (r.uniform(2.4, 3.6), r.uniform(2.8, 3.4), r.uniform(0.9, 1.5), r.uniform(1.2, 1.7), r.uniform(0.8, 1.0))
            if r.random() < 0.9
            else (0, 0, 0, 0, 0)
        )
        b.add((x, ys[0], 0.0), (x + length, ys[1], height), BUILDING, BRICK if brick else PLASTER, colour, windows=win)
        x += length + (r.uniform(0.0, 1.5) if r.random() < 0.5 else 0.0)


def _street_furniture(b: _Boxes, side: int, road: Road, x0: float, x1: float) -> None:
    """Trees (trunk + two crown boxes) and poles on the sidewalk near the kerb."""
    r = b.rng
    kerb = road.half_width
    tree_every = r.uniform(7, 16) if r.random() < 0.75 else 1e9
    x = x0 + r.uniform(0, 10)
    while x < x1:
        y = side * (kerb + r.uniform(0.5, 1.0))
        if r.random() < 0.7:
            w = r.uniform(0.22, 0.4)
            th = r.uniform(2.2, 3.6)
            b.add((x - w / 2, y - w / 2, 0.0), (x + w / 2, y + w / 2, th), TRUNK, BARK, [0.32, 0.24, 0.17])
            cw, ch = r.uniform(2.5, 5.0), r.uniform(2.0, 4.0)
            green = [r.uniform(0.12, 0.3), r.uniform(0.3, 0.45), r.uniform(0.08, 0.15)]
            b.add(
                (x - cw / 2, y - 0.35 * cw, th - 0.4), (x + cw / 2, y + 0.35 * cw, th + ch), VEGETATION, LEAVES, green
            )
            b.add(
                (x - 0.35 * cw, y - cw / 2, th - 0.1),
                (x + 0.35 * cw, y + cw / 2, th + 1.15 * ch),
                VEGETATION,
                LEAVES,
                green,
            )
        x += min(tree_every * r.uniform(0.7, 1.3), r.uniform(8, 30))
        if r.random() < 0.5:
            px = x - r.uniform(2, 5)
            w = r.uniform(0.1, 0.18)
            yp = side * (kerb + r.uniform(0.35, 0.6))
            b.add(
                (px - w / 2, yp - w / 2, 0.0),
                (px + w / 2, yp + w / 2, r.uniform(3.5, 7.0)),
                POLE,
                METAL,
                [0.5, 0.52, 0.55],
            )


def build_scene(cfg: SynthConfig, drive: int) -> Scene:
    """Deterministic scene of drive number `drive` (1-based) for this config and seed."""
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, drive, 1]))
    lane = rng.uniform(3.0, 3.6)
    parking = rng.uniform(2.0, 2.4)
    road = Road(
        half_width=lane + parking,
        lane_width=lane,
        kerb_height=rng.uniform(0.1, 0.16),
        sidewalk_width=rng.uniform(2.0, 4.0),
        centre_line=bool(rng.random() < 0.65),
        edge_lines=bool(rng.random() < 0.4),
        dash=rng.uniform(3.0, 6.0),
        gap=rng.uniform(3.0, 9.0),
    )
    traj = Trajectory.sample(cfg, rng, lane_y=-lane / 2)
    x_end = traj.x_at(cfg.frames / cfg.fps) + 320.0
    x_start = -140.0
    b = _Boxes(rng)
    y_front = road.half_width + road.sidewalk_width
    for side in (1, -1):
        _facade_row(b, side, side * y_front, x_start, x_end, back=False)
        _street_furniture(b, side, road, x_start, x_end)
        yc = side * (road.half_width - parking / 2 - 0.05)
        x = x_start + rng.uniform(0, 5)
        while x < x_end:  # parked cars along the kerb
            if rng.random() < 0.65:
                x += b.car(x, yc, heading=side * -1) + rng.uniform(0.6, 3.0)
            else:
                x += rng.uniform(3, 15)
    x = x_start + rng.uniform(0, 40)  # oncoming traffic in the left lane
    duration = cfg.frames / cfg.fps
    while x < x_end + 15.0 * duration:
        v = -rng.uniform(6, 13)
        x += b.car(x, lane / 2 + rng.uniform(-0.2, 0.2), heading=-1, vx=v, cls=MOVING_CAR) + rng.uniform(25, 90)
    if rng.random() < 0.5:  # a lead car in the ego lane
        b.car(rng.uniform(14, 30), -lane / 2, heading=1, follow=True, cls=MOVING_CAR)
    arr = b.arrays()
    light = {
        "sun": np.array(
            [
                np.cos(a := rng.uniform(0, 2 * np.pi)) * np.cos(e := rng.uniform(0.4, 1.0)),
                np.sin(a) * np.cos(e),
                np.sin(e),
            ],
            np.float32,
        ),
        "ambient": np.float32(rng.uniform(0.45, 0.6)),
        "gain_w": rng.uniform(0.2, 0.6, 2),
        "gain_phase": rng.uniform(0, 2 * np.pi, 2),
        "tint": rng.uniform(0.96, 1.04, 3).astype(np.float32),
        "stereo_gain": np.float32(rng.uniform(0.985, 1.015)),
        "sky_off": rng.uniform(0, 1000, 2).astype(np.float32),
    }
    return Scene(road=road, traj=traj, light=light, **arr)
