"""What the scan GUI test reads off the screen (tests/gui/gui_scan_test.py): screenshots and their
crops, the sidebar's highlighted buttons and alert lines, the captured count and the legend read
with Blender's own font (screen_text.py), colour and outline pixels, projected extents, and the
wrapped lines of the sidebar matched against templates rendered off-screen. Runs inside Blender."""
import re

import bpy
import numpy as np
from mathutils import Vector

import gui_helpers
import screen_text
from gui_helpers import addon_module, region, view3d, win

COUNT_LABEL = "Regions captured "            # the Results headline line (ui/outcome.py)
LEGEND_ALPHABET = "0123456789.\u00b5m ()bestwor"
MM_PER_UNIT = {"\u00b5m": 1e-3, "mm": 1.0, "m": 1e3}


def ui_context():
    area = view3d()
    return bpy.context.temp_override(window=win(), area=area, region=region(area, 'UI'))


def grab():
    """The screen as an (H, W, 3) int array (top row first)."""
    return gui_helpers.grab("/tmp/parisian_gui_scan_grab.ppm").astype(int)


def crop(img, reg, right_margin=0):
    """The pixels of a region (top row first) and the screen row of its top."""
    H = img.shape[0]
    top = H - (reg.y + reg.height)
    return img[top:H - reg.y, reg.x:reg.x + reg.width - right_margin], top


def highlighted_buttons(img):
    """(x, y, height): window coordinates of the centres of the highlighted (blue) buttons in
    the sidebar and their heights in pixels, top first (Plan Cameras is 1.6 rows high)."""
    ui = region(view3d(), 'UI')
    sub, top = crop(img, ui, 30)
    r, g, b = sub[..., 0], sub[..., 1], sub[..., 2]
    mask = (b > 150) & (b - r > 70) & (np.abs(g - 114) < 30)
    rows = np.nonzero(mask.sum(axis=1) > 40)[0]
    out = []
    for grp in (np.split(rows, np.nonzero(np.diff(rows) > 1)[0] + 1) if len(rows) else []):
        cols = np.nonzero(mask[grp].any(axis=0))[0]
        out.append((ui.x + int(cols.mean()), img.shape[0] - (top + int(grp.mean())), len(grp)))
    return out


def alert_lines(img):
    """Lines of text in the sidebar drawn mostly in the alert red (the panel's warnings)."""
    ui = region(view3d(), 'UI')
    sub, _ = crop(img, ui, 30)
    bright = sub.max(axis=2) > 140
    red = bright & (sub[..., 0] - np.maximum(sub[..., 1], sub[..., 2]) > 80)
    rows = np.nonzero(bright.sum(axis=1) >= 3)[0]
    n = 0
    for line in (np.split(rows, np.nonzero(np.diff(rows) > 2)[0] + 1) if len(rows) else []):
        if red[line].sum() > 0.6 * bright[line].sum() and red[line].sum() >= 20:
            n += 1
    return n


def sidebar_pixels(img):
    return crop(img, region(view3d(), 'UI'), 30)[0]


def read_count(img, render):
    """The regions-captured count the sidebar shows, read off the screenshot's pixels with the
    renderer ``render`` (tests/gui/screen_text.py): ``((k, R) or None, detail)``; None when the
    line is not on the screen or a glyph does not match well (NCC below 0.9)."""
    score, sig, _, pen = screen_text.find_line(sidebar_pixels(img), render, COUNT_LABEL)
    if sig is None or score < 0.95:
        return None, f"no '{COUNT_LABEL.strip()}' line on the screen (best match {score:.3f})"
    text, scores = screen_text.read(sig, render, pen, COUNT_LABEL, "0123456789/")
    m = re.fullmatch(r"(\d+)/(\d+)", text)
    worst = min((sc for sc, _ in scores), default=0.0)
    other = max((r for _, r in scores), default=0.0)
    detail = (f"read '{COUNT_LABEL}{text}' (label match {score:.3f}; glyphs: worst match "
              f"{worst:.3f}, best other candidate {other:.3f})")
    return ((int(m[1]), int(m[2])) if m and worst >= 0.9 else None), detail


def read_legend(img, render):
    """The precision legend's range as the sidebar shows it, read off the screenshot's pixels:
    ``([(lo_mm, tol_mm), (hi_mm, tol_mm)] or None, detail)``, ``tol_mm`` half a unit of the
    last digit drawn (the labels have 3 significant digits)."""
    score, sig, _, pen = screen_text.find_line(sidebar_pixels(img), render, "(best)")
    if sig is None:
        return None, "no text in the sidebar"
    texts, worst = [], 1.0
    for cols in screen_text.clusters(sig, 12):
        text, scores = screen_text.read_cluster(sig, render, cols, LEGEND_ALPHABET, pen[1])
        texts.append(text)
        worst = min([worst] + [sc for sc, _ in scores])
    detail = f"read {texts} ('(best)' match {score:.3f}; glyphs: worst match {worst:.3f})"
    got = [re.fullmatch(r"(\d+(?:\.(\d+))?) (\u00b5m|mm|m) \((best|worst)\)", t) for t in texts]
    if len(got) != 2 or not all(got) or [g[4] for g in got] != ["best", "worst"] or worst < 0.9:
        return None, detail
    return [(float(g[1]) * MM_PER_UNIT[g[3]], 0.5 * 10.0 ** -len(g[2] or "") * MM_PER_UNIT[g[3]])
            for g in got], detail


def legend_matches(read, lo, hi):
    """Whether a legend read off the screen is ``lo .. hi`` (mm) to its printed digits."""
    return read is not None and all(abs(v - want) <= tol * (1 + 1e-9)
                                    for (v, tol), want in zip(read, (lo, hi)))


def redraw_sidebar():
    region(view3d(), 'UI').tag_redraw()
    yield 0.6


def colour_pixels(img, reg, rgb, tol):
    sub, _ = crop(img, reg)
    return int(np.all(np.abs(sub - np.asarray(rgb)) <= tol, axis=2).sum())


def scroll_sidebar(steps, down=True):
    ui = region(view3d(), 'UI')
    x, y = ui.x + ui.width // 2, ui.y + ui.height // 2
    w = win()
    w.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
    yield 0.1
    for _ in range(steps):
        w.event_simulate('WHEELDOWNMOUSE' if down else 'WHEELUPMOUSE', 'PRESS', x=x, y=y)
        yield 0.05
    yield 0.4


def find_on_screen(reader, steps=5, tries=8):
    """Scroll the sidebar down until ``reader(screen)`` reads something (a generator: yield
    from it).  Returns ``(value, detail, img, scrolled)``; the sidebar stays where it was
    read."""
    scrolled = 0
    while True:
        img = grab()
        value, detail = reader(img)
        if value is not None or scrolled >= steps * tries:
            return value, detail, img, scrolled
        yield from scroll_sidebar(steps)
        scrolled += steps


def span(points):
    """The largest distance between two of the points (an outline's size, whatever its
    orientation)."""
    p = np.asarray(points, float)
    return float(np.linalg.norm(p[:, None] - p[None], axis=2).max())


def components(mask):
    """The 8-connected components of a boolean image: [(n_pixels, width, height, (cx, cy))],
    largest first (a flood fill over the set pixels)."""
    ys, xs = np.nonzero(mask)
    todo = set(zip(ys.tolist(), xs.tolist()))
    out = []
    while todo:
        stack = [todo.pop()]
        pix = []
        while stack:
            y, x = stack.pop()
            pix.append((y, x))
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    q = (y + dy, x + dx)
                    if q in todo:
                        todo.remove(q)
                        stack.append(q)
        a = np.array(pix)
        h, w = np.ptp(a[:, 0]) + 1, np.ptp(a[:, 1]) + 1
        out.append((len(pix), int(w), int(h), (float(a[:, 1].mean()), float(a[:, 0].mean()))))
    return sorted(out, reverse=True)


def free_view(view_mod):
    """(WINDOW region, its width not covered by the sidebar)."""
    area = view3d()
    wr = region(area, 'WINDOW')
    return wr, wr.width - view_mod._covered_right(area, wr)


def projected_extent(wr, r3d, points):
    """(width, height) in pixels of world points projected into the view (None: behind it)."""
    from bpy_extras.view3d_utils import location_3d_to_region_2d
    p = [location_3d_to_region_2d(wr, r3d, Vector(q)) for q in points]
    if any(v is None for v in p):
        return None
    xs, ys = [v.x for v in p], [v.y for v in p]
    return max(xs) - min(xs), max(ys) - min(ys), min(xs), max(xs), min(ys), max(ys)


def outline_pixels(plan_collection):
    """What the planned cameras add to the viewport (a generator: yield from it): the pixels
    that change when the plan's collection is hidden, in the part of the view the sidebar
    leaves free; ``(mask, screenshot with the cameras)``."""
    view = addon_module("ui.ops.view")
    wr, free_w = free_view(view)
    wr.tag_redraw()
    yield 0.8
    shown = grab()
    plan_collection.hide_viewport = True
    wr.tag_redraw()
    yield 0.8
    hidden = grab()
    plan_collection.hide_viewport = False
    wr.tag_redraw()
    yield 0.8
    a, _ = crop(shown, wr, wr.width - free_w)
    b, _ = crop(hidden, wr, wr.width - free_w)
    return np.abs(a - b).max(axis=2) > 40, shown


def measure_outlines(cams, obj, plan_collection, camera_draw):
    """The drawn outlines against the object, in screen pixels (a generator): the changed
    pixels' components (one per camera where outlines do not overlap on the screen), the
    outline each camera should have (its drawn segments projected) and the object's extent
    (its vertices projected)."""
    r3d = view3d().spaces.active.region_3d
    r3d.update()
    mask, shot = yield from outline_pixels(plan_collection)
    wr = region(view3d(), 'WINDOW')
    comps = [c for c in components(mask) if c[0] >= 15]
    scene = bpy.context.scene
    expected = [projected_extent(wr, r3d, camera_draw.camera_segments(c, scene)) for c in cams]
    expected = [max(e[0], e[1]) for e in expected if e is not None]
    ob_ext = projected_extent(wr, r3d, [obj.matrix_world @ v.co for v in obj.data.vertices])
    over = 0.0
    if ob_ext:       # the share of the object's box on the screen the outlines cover
        x0, x1 = int(max(ob_ext[2], 0)), int(min(ob_ext[3], mask.shape[1]))
        r0, r1 = int(max(wr.height - ob_ext[5], 0)), int(min(wr.height - ob_ext[4], mask.shape[0]))
        box = mask[r0:r1, x0:x1]
        over = float(box.mean()) if box.size else 0.0
    return {"components": len(comps), "object_box_covered": over,
            "drawn_px": [max(c[1], c[2]) for c in comps],
            "drawn_median_px": float(np.median([max(c[1], c[2]) for c in comps])) if comps else 0.0,
            "drawn_max_px": max((max(c[1], c[2]) for c in comps), default=0),
            "expected_median_px": float(np.median(expected)) if expected else 0.0,
            "object_px": max(ob_ext[0], ob_ext[1]) if ob_ext else 0.0,
            "changed_pixels": int(mask.sum())}, shot


def outlines_ok(m):
    """The outlines are readable: each smaller than the object on the screen (median under 3/4
    of it, none larger than it) and as large as the camera's display size makes it."""
    return (m["components"] >= 3 and m["object_px"] > 50
            and m["drawn_median_px"] < 0.75 * m["object_px"]
            and m["drawn_max_px"] < m["object_px"]
            and abs(m["drawn_median_px"] - m["expected_median_px"]) < 0.4 * m["expected_median_px"])


_TEMPLATES = {}
# a line drawn whole matches its template at 0.97-0.999 on these screenshots; lines Blender cut
# with "..." matched at 0.29-0.35 (before the wrap width was measured)
MATCH = 0.95


def text_template(render, text):
    """The glyph coverage of ``text`` as Blender's font draws it, cropped to its ink."""
    text_templates(render, [text])
    return _TEMPLATES[text]


def text_templates(render, texts):
    """Render the templates of ``texts`` not rendered yet, in one off-screen buffer."""
    todo = [t for t in dict.fromkeys(texts) if t not in _TEMPLATES]
    if not todo:
        return
    for text, img in zip(todo, render(todo, (40, 1000), (4, 28))):
        rows = np.nonzero((img > screen_text.GLYPH).any(axis=1))[0]
        cols = np.nonzero((img > screen_text.GLYPH).any(axis=0))[0]
        _TEMPLATES[text] = (img[rows[0]:rows[-1] + 1, cols[0]:cols[-1] + 1]
                            if len(rows) else None)


def scroll_top():
    """The sidebar scrolled back to its top (a generator)."""
    ui = region(view3d(), 'UI')
    x, y = ui.x + ui.width // 2, ui.y + ui.height // 2
    w = win()
    w.event_simulate('MOUSEMOVE', 'NOTHING', x=x, y=y)
    for _ in range(60):
        w.event_simulate('WHEELUPMOUSE', 'PRESS', x=x, y=y)
    yield 0.6


def match_lines(img, render, lines, best):
    """Update ``best`` (text: best NCC so far) with how well each line of ``lines`` matches the
    sidebar on this screenshot, aligned with the right end of an ink run of a text line at least
    as wide as the line (the label's icon may come before it): a line drawn whole matches at
    0.97 or more; one Blender cut with "..." ends otherwise and does not."""
    sub = crop(img, region(view3d(), 'UI'), 6)[0]     # (the scrollbar's strip left out)
    cands = []
    for band in screen_text.text_lines(sub):
        sig, _ = screen_text.strip_of(sub, band)
        if sig.max() <= 0:
            continue
        cands += [(sig, c0, c1) for c0, c1 in screen_text.clusters(sig, 12)]
    text_templates(render, [t.strip() for t in lines if t.strip()])
    for text in lines:
        if best.get(text, -1.0) >= MATCH or not text.strip():
            continue
        tmpl = text_template(render, text.strip())
        best.setdefault(text, -1.0)
        if tmpl is None:
            continue
        th, tw = tmpl.shape
        for sig, c0, c1 in cands:
            if c1 - c0 < tw - 2 or th > sig.shape[0]:
                continue
            win = sig[:, max(0, c1 - tw - 2):min(sig.shape[1], c1 + 2)]
            if win.shape[1] >= tw:
                best[text] = max(best[text], float(screen_text._ncc_map(win, tmpl).max()))
    return best


def find_anywhere(img, render, texts):
    """{text: best NCC anywhere in the sidebar's text lines} (buttons too: no alignment)."""
    sub = crop(img, region(view3d(), 'UI'), 6)[0]
    strips = [screen_text.strip_of(sub, band)[0] for band in screen_text.text_lines(sub)]
    out = {}
    for text in texts:
        tmpl = text_template(render, text)
        out[text] = max((float(screen_text._ncc_map(sig, tmpl).max()) for sig in strips
                         if tmpl.shape[0] <= sig.shape[0] and tmpl.shape[1] <= sig.shape[1]),
                        default=-1.0)
    return out
