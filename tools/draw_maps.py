#!/usr/bin/env python3
"""Draws the hand-drawn test maps of assets/maps/handdrawn/ from geometric primitives.

Standard library only. Each map is drawn on a grid of rock by carving thick segments,
polylines, boxes, ellipses and a spiral (a cell is carved when its centre lies within half the
width of the shape), then written in cavenav's text map format (v1: '#' wall, '.' free, 'S'
start, '; heading = ...'). These maps are drawn by hand here, not by cavenav's generators.

    python3 tools/draw_maps.py                 # rewrite assets/maps/handdrawn/*.txt
    python3 tools/draw_maps.py --check         # exit 1 if a file differs from what is drawn
    python3 tools/draw_maps.py --png DIR       # also write a preview PNG of each map

Every map is tidied and checked as it is drawn: the free cells a body of radius 1 (the 3 x 3
block round a cell centre) cannot touch from the start, moving between cell centres where it
fits, are filled in (the tips of round ends: a handful per map), and then the border must be
rock and the body must fit at the start, as cavenav's check_map wants.
"""

import argparse
import math
import os
import struct
import sys
import zlib

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "assets", "maps", "handdrawn")


class Canvas:
    """A grid of rock to carve; (x, y) cells, y down, the centre of a cell at (x + 0.5, y + 0.5)."""

    def __init__(self, w, h):
        self.w, self.h = w, h
        self.free = [[False] * w for _ in range(h)]
        self.start = None
        self.heading = -90

    def carve(self, x, y):
        if 1 <= x < self.w - 1 and 1 <= y < self.h - 1:
            self.free[y][x] = True

    def fill(self, x, y):
        if 0 <= x < self.w and 0 <= y < self.h:
            self.free[y][x] = False

    def box(self, x0, y0, x1, y1):
        """Carves the cells [x0, x1) x [y0, y1)."""
        for y in range(y0, y1):
            for x in range(x0, x1):
                self.carve(x, y)

    def rock(self, x0, y0, x1, y1):
        """Fills the cells [x0, x1) x [y0, y1) with rock (a pillar, rubble)."""
        for y in range(y0, y1):
            for x in range(x0, x1):
                self.fill(x, y)

    def segment(self, a, b, width):
        """A straight drift `width` wide with round ends, centre line a..b."""
        half = width / 2.0
        for y in range(int(min(a[1], b[1]) - half) - 1, int(max(a[1], b[1]) + half) + 2):
            for x in range(int(min(a[0], b[0]) - half) - 1, int(max(a[0], b[0]) + half) + 2):
                if distance_to_segment((x + 0.5, y + 0.5), a, b) <= half:
                    self.carve(x, y)

    def polyline(self, points, width, closed=False):
        pairs = list(zip(points, points[1:]))
        if closed:
            pairs.append((points[-1], points[0]))
        for a, b in pairs:
            self.segment(a, b, width)

    def ellipse(self, c, rx, ry):
        for y in range(int(c[1] - ry) - 1, int(c[1] + ry) + 2):
            for x in range(int(c[0] - rx) - 1, int(c[0] + rx) + 2):
                dx, dy = (x + 0.5 - c[0]) / rx, (y + 0.5 - c[1]) / ry
                if dx * dx + dy * dy <= 1.0:
                    self.carve(x, y)

    def set_start(self, x, y, heading):
        self.start, self.heading = (x, y), heading

    def text(self, notes):
        lines = ["; cavenav map v1"] + ["; " + n for n in notes] + ["; heading = %s" % fmt(self.heading)]
        for y in range(self.h):
            row = []
            for x in range(self.w):
                if (x, y) == self.start:
                    row.append("S")
                else:
                    row.append("." if self.free[y][x] else "#")
            lines.append("".join(row))
        return "\n".join(lines) + "\n"


def fmt(v):
    return str(int(v)) if float(v).is_integer() else str(v)


def distance_to_segment(p, a, b):
    abx, aby = b[0] - a[0], b[1] - a[1]
    n = abx * abx + aby * aby
    t = 0.0 if n == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * abx + (p[1] - a[1]) * aby) / n))
    return math.hypot(p[0] - a[0] - abx * t, p[1] - a[1] - aby * t)


def along(p, deg, length):
    """The point `length` from p at `deg` degrees (0 is +x, 90 is +y: down)."""
    r = math.radians(deg)
    return (p[0] + length * math.cos(r), p[1] + length * math.sin(r))


def polygon(c, radius, sides, phase=0.0):
    return [along(c, phase + k * 360.0 / sides, radius) for k in range(sides)]


# The maps -------------------------------------------------------------------------------------


def drift():
    """A drift with dead-end side branches at varied angles (80 x 60)."""
    m = Canvas(80, 60)
    main = [(6.5, 30.5), (24, 26), (44, 33), (74, 28)]
    m.polyline(main, 6)
    m.segment((18, 27.5), (6.7, 19.3), 6)       # back and up, 130 degrees to the way on
    m.segment((30, 28), (47, 17.7), 6)          # up and on, 50 degrees
    m.segment((47, 17.7), (50, 6), 6)           # ... with a dog-leg
    m.segment((38, 31), (20, 39.8), 6)          # back and down, 135 degrees
    m.segment((52, 31.5), (70, 52), 6)          # down and on, 58 degrees
    m.segment((66, 29), (59.3, 10.2), 6)        # up, 100 degrees
    m.set_start(6, 30, 0)
    return m, ["a drift with five dead-end side branches at 50-135 degrees to the way on, one with a dog-leg"]


def loop():
    """A loop round a pillar block, an access drift and a spur (80 x 60)."""
    m = Canvas(80, 60)
    m.polyline([(30, 12), (66, 12), (66, 46), (30, 46)], 6, closed=True)   # round a 30 x 28 block
    m.segment((6.5, 29.5), (30, 29.5), 6)                                  # the way in
    m.segment((66, 46), (74, 54), 6)                                       # a spur off a corner
    m.segment((48, 12), (48, 5), 6)                                        # and a stub
    m.set_start(6, 29, 0)
    return m, ["a loop round a pillar block (30 x 28 cells), a drift in and two dead-end stubs"]


def chambers():
    """Chambers joined by 7-cell passages (80 x 60)."""
    m = Canvas(80, 60)
    rooms = [((13, 14), 8, 7), ((45, 12), 9, 7), ((68, 30), 8, 10), ((40, 45), 10, 8), ((12, 46), 7, 7)]
    for c, rx, ry in rooms:
        m.ellipse(c, rx, ry)
    for a, b in [(0, 1), (1, 2), (2, 3), (3, 4), (0, 4)]:
        m.segment(rooms[a][0], rooms[b][0], 7)
    m.set_start(13, 14, 0)
    return m, ["five chambers joined by passages 7 cells wide (one loop)"]


def zigzag():
    """A zig-zag ramp: legs at +-60 degrees, each V-turn 120 degrees (92 x 52)."""
    m = Canvas(92, 52)
    p = (8.5, 8.5)
    points = [p]
    for k in range(4):
        p = along(p, 60 if k % 2 == 0 else -60, 40)
        points.append(p)
    m.polyline(points, 6)
    m.set_start(8, 8, 60)
    return m, ["a zig-zag ramp of four legs 40 cells long at +-60 degrees: three V-turns of 120 degrees"]


def pillars():
    """A room-and-pillar panel: 5 x 4 pillars of 8 cells, entries 5 wide, two robbed, rubble (80 x 60)."""
    m = Canvas(80, 60)
    x0, y0, e, p = 5, 1, 5, 8
    m.box(x0, y0, x0 + 5 * (p + e) + e, y0 + 4 * (p + e) + e)
    robbed = {(2, 1), (4, 3)}
    for j in range(4):
        for i in range(5):
            if (i, j) not in robbed:
                px, py = x0 + e + i * (p + e), y0 + e + j * (p + e)
                m.rock(px, py, px + p, py + p)
    # Rubble closing three crosscuts.
    for i, j, across in [(1, 1, True), (3, 2, False), (0, 3, True)]:
        cx, cy = x0 + i * (p + e), y0 + j * (p + e)
        if across:
            m.rock(cx + e, cy, cx + p + e, cy + e)
        else:
            m.rock(cx, cy + e, cx + e, cy + p + e)
    m.set_start(7, 3, 0)
    return m, ["a room-and-pillar panel: 5 x 4 pillars of 8 cells, entries 5 wide, two pillars robbed, three crosscuts closed"]


def spiral():
    """A spiral drift into the middle of the map (80 x 60)."""
    m = Canvas(80, 60)
    c, r0, r1, pitch = (40, 30), 5.0, 26.0, 11.0
    points = []
    theta = 0.0
    while True:
        r = r1 - pitch * theta / (2 * math.pi)
        if r < r0:
            break
        points.append(along(c, math.degrees(theta), r))
        theta += 1.5 / max(r, 1.0)
    m.polyline(points, 5)
    m.set_start(int(points[0][0]), int(points[0][1]), 90)
    return m, ["a spiral drift 5 cells wide, turns 11 cells apart, from the rim to the middle"]


def pinch():
    """An S-drift 7 cells wide with a 4-cell pinch in its middle leg (80 x 60)."""
    m = Canvas(80, 60)
    w = 7
    m.segment((8.5, 10.5), (58.5, 10.5), w)
    arc(m, (58.5, 20.5), 10, -90, 90, w)
    m.segment((58.5, 30.5), (22.5, 30.5), w)
    arc(m, (22.5, 40.5), 10, 270, 90, w)
    m.segment((22.5, 50.5), (72.5, 50.5), w)
    # The pinch: rows 27..33 are the drift; over x 39..41 only rows 29..32 stay open.
    m.rock(39, 27, 42, 29)
    m.rock(39, 33, 42, 34)
    m.set_start(8, 10, 0)
    return m, ["an S-drift 7 cells wide with a pinch 4 cells wide and 3 long in its middle leg"]


def arc(m, c, r, a0, a1, width):
    """A drift along the circle round c from angle a0 to a1 (degrees, stepping either way)."""
    n = int(abs(a1 - a0) / 5)
    pts = [along(c, a0 + (a1 - a0) * k / n, r) for k in range(n + 1)]
    m.polyline(pts, width)


def large():
    """A large map mixing them all (120 x 90)."""
    m = Canvas(120, 90)
    # The main drift, west to east, with two dead-end branches.
    main = [(6.5, 46.5), (30, 44), (60, 48), (88, 44), (114, 46)]
    m.polyline(main, 6)
    m.segment((44, 46), (52, 64), 6)            # a branch down, 70 degrees
    m.segment((100, 45), (108, 62), 6)          # and another
    # North-west: a room-and-pillar panel of 3 x 2 pillars, a drift down to the main drift.
    x0, y0, e, p = 5, 5, 5, 7
    m.box(x0, y0, x0 + 3 * (p + e) + e, y0 + 2 * (p + e) + e)
    for j in range(2):
        for i in range(3):
            px, py = x0 + e + i * (p + e), y0 + e + j * (p + e)
            m.rock(px, py, px + p, py + p)
    m.segment((23.5, 31), (23.5, 45), 6)
    # North: a zig-zag ramp up from the main drift, legs 25 degrees off level, V-turns of 130.
    q = (56, 40)
    zig = [(56, 46), q]
    for deg in [-25, -155, -25]:
        q = along(q, deg, 20)
        zig.append(q)
    m.polyline(zig, 6)
    # North-east: a loop round a hexagonal pillar block.
    ring = polygon((98, 20), 12, 6, 0)
    m.polyline(ring, 6, closed=True)
    m.segment((92, 30.4), (88, 44), 6)
    # South-west: three chambers joined by 7-cell passages.
    rooms = [((16, 72), 8, 7), ((40, 78), 7, 6), ((30, 60), 5, 4)]
    for c, rx, ry in rooms:
        m.ellipse(c, rx, ry)
    m.segment(rooms[0][0], rooms[1][0], 7)
    m.segment(rooms[0][0], rooms[2][0], 7)
    m.segment(rooms[2][0], (30, 45), 7)
    # South-east: an S-drift with a 3-cell pinch, ending in a chamber.
    m.segment((76.5, 47), (76.5, 66.5), 7)
    m.segment((76.5, 66.5), (94.5, 66.5), 7)
    m.segment((94.5, 66.5), (94.5, 80.5), 7)
    m.ellipse((104, 80), 8, 6)
    m.rock(73, 55, 75, 58)                      # cells 73..79 across: only 75..77 stay open
    m.rock(78, 55, 80, 58)
    m.set_start(6, 46, 0)
    return m, ["120 x 90: a drift with branches, a room-and-pillar panel, a zig-zag ramp, a loop round a "
               "hexagonal block, chambers joined by 7-cell passages, and an S-drift with a 3-cell pinch"]


MAPS = [("drift", drift), ("loop", loop), ("chambers", chambers), ("zigzag", zigzag),
        ("pillars", pillars), ("spiral", spiral), ("pinch", pinch), ("large", large)]


# Checks ---------------------------------------------------------------------------------------


def reach(m):
    """The free cells the body (the 3 x 3 block round a cell centre) touches from the start, moving
    between cell centres where it fits; None when it does not fit at the start."""
    safe = [[0 < x < m.w - 1 and 0 < y < m.h - 1 and all(m.free[y + dy][x + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1))
             for x in range(m.w)] for y in range(m.h)]
    sx, sy = m.start
    if not safe[sy][sx]:
        return None
    seen, stack = {(sx, sy)}, [(sx, sy)]
    while stack:
        x, y = stack.pop()
        for nx, ny in ((x - 1, y), (x + 1, y), (x, y - 1), (x, y + 1)):
            if safe[ny][nx] and (nx, ny) not in seen:
                seen.add((nx, ny))
                stack.append((nx, ny))
    return {(x + dx, y + dy) for x, y in seen for dx in (-1, 0, 1) for dy in (-1, 0, 1)}


def tidy(m):
    """Fills the free cells the body cannot touch (the tips of round ends, slivers); returns how
    many, so that a shape drawn too narrow shows."""
    touched = reach(m) or set()
    out = [(x, y) for y in range(m.h) for x in range(m.w) if m.free[y][x] and (x, y) not in touched]
    for x, y in out:
        m.fill(x, y)
    return len(out)


def check(name, m):
    """The body (3 x 3 block) fits at the start and reaches every free cell; the border is rock."""
    problems = []
    for x in range(m.w):
        if m.free[0][x] or m.free[m.h - 1][x]:
            problems.append("the border is open at column %d" % x)
    touched = reach(m)
    if touched is None:
        return problems + ["the body does not fit at the start (%d, %d)" % m.start]
    out = [(x, y) for y in range(m.h) for x in range(m.w) if m.free[y][x] and (x, y) not in touched]
    if out:
        problems.append("%d free cells out of the body's reach, e.g. %s" % (len(out), out[:3]))
    return problems


def png(path, m):
    """A preview: walls dark grey, floor white, the start green."""
    raw = b""
    for y in range(m.h):
        raw += b"\x00"
        for x in range(m.w):
            raw += bytes((0, 200, 0) if (x, y) == m.start else (255, 255, 255) if m.free[y][x] else (64, 64, 64))

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    head = struct.pack(">IIBBBBB", m.w, m.h, 8, 2, 0, 0, 0)
    with open(path, "wb") as f:
        f.write(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", head) + chunk(b"IDAT", zlib.compress(raw)) + chunk(b"IEND", b""))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="compare with the files instead of writing them")
    ap.add_argument("--png", metavar="DIR", help="also write a preview PNG of each map into DIR")
    ap.add_argument("--out", default=OUT, help="folder of the maps (default assets/maps/handdrawn)")
    args = ap.parse_args()
    bad = 0
    for name, draw in MAPS:
        m, notes = draw()
        filled = tidy(m)
        if filled > 20:
            print("%s: %d cells out of the body's reach filled in: a shape too narrow?" % (name, filled), file=sys.stderr)
        problems = check(name, m)
        for p in problems:
            print("%s: %s" % (name, p), file=sys.stderr)
        bad += bool(problems)
        text = m.text(["handdrawn/%s: drawn by tools/draw_maps.py" % name] + notes
                      + ["no goal: each episode draws one (place_goal)"])
        path = os.path.join(args.out, name + ".txt")
        if args.check:
            try:
                with open(path) as f:
                    same = f.read() == text
            except OSError:
                same = False
            if not same:
                print("%s differs from what tools/draw_maps.py draws" % path, file=sys.stderr)
                bad += 1
        else:
            os.makedirs(args.out, exist_ok=True)
            with open(path, "w") as f:
                f.write(text)
        if args.png:
            os.makedirs(args.png, exist_ok=True)
            png(os.path.join(args.png, name + ".png"), m)
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
