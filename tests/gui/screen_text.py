"""Reading text off a screenshot of Blender's UI without OCR (used by tests/gui/gui_scan_test.py).

Blender draws its UI text with BLF, the default font at the widget style's size (``points`` x
the UI scale), the pen at whole pixels.  The same font drawn with ``blf`` into an off-screen
buffer at that size reproduces a screenshot's glyphs almost pixel for pixel (normalised
cross-correlation about 0.996 on a sidebar line), so a line can be *read* by growing a string
one character at a time: every candidate character of an alphabet is appended, the strings are
drawn at the line's pen position and compared with the screen over the new glyph (and the one
before it), and the best candidate is kept.  The glyph shapes, advances and kerning are the
font's own; nothing about the text is assumed beyond the alphabet (and, to find a line, a
known label such as "Regions captured ").  A line ends where no ink follows within two spaces.

Conventions: images are numpy arrays, top row first; a *pen* is ``(x, baseline_row)`` in the
coordinates of the strip being read; a *renderer* is a callable ``render(texts, shape, pen)``
returning a float array ``(len(texts), h, w)`` of glyph coverage (0..1), each text drawn with
its pen at ``pen`` on a blank ``shape = (h, w)`` canvas.  ``blf_renderer`` is Blender's (GUI
only: it draws on the GPU); tests/ui/test_screen_text.py uses another font through Pillow.
Everything else is plain numpy.
"""
from __future__ import annotations

import numpy as np

GLYPH = 0.05          # coverage above which a rendered pixel counts as ink
LINE_INK = 150.0      # ink (summed |RGB - background|, 0..765) above which a screen pixel is text
PAD = 4               # rows above and below a text line kept in its strip


def ink(rgb):
    """The text signal of a screen crop ``(h, w, 3)`` (RGB 0..255): each pixel's summed absolute
    difference from the crop's median colour (its background).  For text of one colour blended
    over one background colour this is the glyph coverage times a constant, which normalised
    correlation ignores."""
    rgb = np.asarray(rgb, float)
    bg = np.median(rgb.reshape(-1, 3), axis=0)
    return np.abs(rgb - bg).sum(axis=2)


def ncc(a, b):
    """Normalised cross-correlation of two equal-shape arrays (-1..1; 0 when one is flat)."""
    a = np.asarray(a, float) - np.mean(a)
    b = np.asarray(b, float) - np.mean(b)
    d = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / d) if d > 0 else 0.0


def _runs(mask, gap):
    """(start, stop) of the runs of True in a 1-D mask, runs closer than ``gap`` merged."""
    idx = np.nonzero(mask)[0]
    if not len(idx):
        return []
    cuts = np.nonzero(np.diff(idx) > gap)[0]
    starts = np.r_[idx[0], idx[cuts + 1]]
    stops = np.r_[idx[cuts], idx[-1]] + 1
    return list(zip(starts.tolist(), stops.tolist()))


def text_lines(rgb):
    """Row bands ``(top, bottom)`` of a screen crop that hold text (or icons): runs of rows with
    at least 3 pixels of ink, blank gaps of 2 rows or more between them."""
    sig = ink(rgb)
    return _runs((sig > LINE_INK).sum(axis=1) >= 3, 2)


def strip_of(rgb, band):
    """The ink of the rows of a text line with ``PAD`` rows either side, and its first row."""
    top = max(0, band[0] - PAD)
    return ink(rgb[top:band[1] + PAD]), top


def _ink_cols(img):
    cols = np.nonzero((img > GLYPH).any(axis=0))[0]
    return (int(cols[0]), int(cols[-1])) if len(cols) else None


def _bbox(img):
    rows = np.nonzero((img > GLYPH).any(axis=1))[0]
    cols = np.nonzero((img > GLYPH).any(axis=0))[0]
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def _shift(img, dx):
    """``img`` moved ``dx`` columns to the right (blank columns enter)."""
    out = np.zeros_like(img)
    if dx >= 0:
        out[:, dx:] = img[:, :img.shape[1] - dx]
    else:
        out[:, :dx] = img[:, -dx:]
    return out


def _ncc_map(sig, tmpl):
    """NCC of ``tmpl`` at every offset inside ``sig``: array (H-h+1, W-w+1)."""
    from numpy.lib.stride_tricks import sliding_window_view
    t = tmpl - tmpl.mean()
    t = t / max(np.linalg.norm(t), 1e-12)
    win = sliding_window_view(sig, tmpl.shape)
    d = win - win.mean(axis=(2, 3), keepdims=True)
    norm = np.sqrt((d * d).sum(axis=(2, 3)))
    return (d * t).sum(axis=(2, 3)) / np.maximum(norm, 1e-12)


def locate(sig, render, text):
    """Where ``text`` is drawn in a strip: ``(score, pen)``, the best NCC of the text's glyphs
    over every offset inside the strip (``(-1, None)`` when it does not fit)."""
    h, w = sig.shape
    pen0 = (4, 2 * h)           # room for ascenders above and descenders below
    img = render([text], (3 * h, w + 8), pen0)[0]
    if _ink_cols(img) is None:
        return -1.0, None
    r0, r1, c0, c1 = _bbox(img)
    tmpl = img[r0:r1, c0:c1]
    if tmpl.shape[0] > h or tmpl.shape[1] > w:
        return -1.0, None
    m = _ncc_map(sig, tmpl)
    dy, dx = np.unravel_index(int(np.argmax(m)), m.shape)
    pen = (int(dx - c0 + pen0[0]), int(dy - r0 + pen0[1]))
    return float(m[dy, dx]), pen


def find_line(rgb, render, label):
    """The text line of a screen crop that holds ``label``: ``(score, strip, top, pen)``
    for the band where the label matches best (``strip`` its ink, ``top`` its first row in
    the crop, ``pen`` the label's pen in the strip), or ``(score, None, None, None)`` when
    no line holds it."""
    best = (-1.0, None, None, None)
    for band in text_lines(rgb):
        sig, top = strip_of(rgb, band)
        score, pen = locate(sig, render, label)
        if pen is not None and score > best[0]:
            best = (score, sig, top, pen)
    return best


def read(sig, render, pen, prefix, alphabet, max_chars=40):
    """Read on from ``prefix`` (drawn with its pen at ``pen`` in the strip ``sig``): the
    characters of ``alphabet`` that follow it, one at a time.  Returns ``(text, scores)``: the
    characters read (without the prefix) and, for each, ``(score, runner_up)``: the NCC of the
    chosen candidate over its glyph and the previous one, and the next best candidate's.  A
    space in the alphabet is read only before another character; the line ends where the
    strip has no ink within two spaces of the last glyph."""
    shape = sig.shape
    glyphs = [c for c in dict.fromkeys(alphabet) if c != " "]
    cands = glyphs + ([" " + c for c in glyphs] if " " in alphabet else [])
    two = render(["0 0", "00"], shape, pen)
    space = _ink_cols(two[0])[1] - _ink_cols(two[1])[1]
    ink_on = sig > 0.25 * sig.max()
    head = prefix.rstrip()
    cur, before = render([prefix, head[:-1]], shape, pen)
    if _ink_cols(cur) is None:
        right, left = pen[0], pen[0]
    else:
        right = _ink_cols(cur)[1]
        changed = np.nonzero((np.abs(cur - before) > GLYPH).any(axis=0))[0]
        left = int(changed[0]) if len(changed) else _ink_cols(cur)[0]
    text, scores = "", []
    for _ in range(max_chars):
        if not ink_on[:, right + 1:right + 1 + 2 * space].any():
            break
        imgs = render([prefix + text + c for c in cands], shape, pen)
        scored = []
        for c, img in zip(cands, imgs):
            cols = _ink_cols(img)
            if cols is None or cols[1] <= right:
                continue
            a, b = max(0, left - 1), cols[1] + 1
            scored.append((ncc(sig[:, a:b], img[:, a:b]), c, img))
        if not scored:
            break
        scored.sort(key=lambda t: -t[0])
        s, c, img = scored[0]
        changed = np.nonzero((np.abs(img - cur) > GLYPH).any(axis=0))[0]
        left, right, cur = int(changed[0]), _ink_cols(img)[1], img
        text += c
        scores.append((round(s, 4), round(scored[1][0] if len(scored) > 1 else -1.0, 4)))
    return text, scores


def clusters(sig, gap):
    """Column runs ``(start, stop)`` of a strip's ink, runs closer than ``gap`` merged (the
    separate labels of one layout row)."""
    return _runs((sig > 0.25 * sig.max()).any(axis=0), gap)


def read_cluster(sig, render, cols, alphabet, baseline):
    """Read a label that starts at the ink run ``cols`` of a strip, on the line whose baseline
    row is ``baseline``, its first character unknown: the character of ``alphabet`` whose glyph
    best matches the run's left edge (over the strip's full height, so that a small glyph does
    not fit inside a large one) gives the pen, then ``read`` goes on.  Returns
    ``(text, scores)`` as ``read`` does, the first character's ``(score, runner_up)`` first."""
    a, b = cols
    sub = sig[:, :b + 2]
    glyphs = [c for c in dict.fromkeys(alphabet) if c != " "]
    found = []
    for c, img in zip(glyphs, render(glyphs, sub.shape, (a, baseline))):
        ic = _ink_cols(img)
        if ic is None:
            continue
        for left in range(a - 2, a + 2):        # the glyph's left ink column
            x = a + left - ic[0]                # its pen
            if x < 0 or ic[1] + x - a + 1 >= sub.shape[1]:
                continue
            moved = _shift(img, x - a)
            lo, hi = max(0, left - 1), ic[1] + x - a + 2
            found.append((ncc(sub[:, lo:hi], moved[:, lo:hi]), c, (x, baseline)))
    if not found:
        return "", []
    found.sort(key=lambda t: -t[0])
    s, c, pen = found[0]
    runner = next((t[0] for t in found if t[1] != c), -1.0)
    text, scores = read(sub, render, pen, c, alphabet)
    return c + text, [(round(s, 4), round(runner, 4))] + scores


def _buffer_array(buf):
    """A ``gpu.types.Buffer`` as a row-major numpy array of its dimensions.  Blender 4.3's
    Buffer exports its (row-major) memory with column-major strides, so ``np.asarray`` alone
    transposes it; ``to_list`` is right but about 100 times slower."""
    a = np.asarray(buf)
    if not a.flags.c_contiguous and a.flags.f_contiguous:
        a = a.ravel(order="F").reshape(a.shape)
    return a


def blf_renderer(size_px, font_id=0):
    """A renderer drawing with Blender's ``blf`` (the UI's font by default) at ``size_px`` into a
    GPU off-screen buffer, every text in its own band of one buffer (one read-back per call).
    Needs Blender with its GUI (the GPU module draws nothing in background mode)."""
    import blf
    import gpu
    from mathutils import Matrix

    def render(texts, shape, pen):
        h, w = shape
        n = len(texts)
        off = gpu.types.GPUOffScreen(w, h * n)
        try:
            with off.bind():
                fb = gpu.state.active_framebuffer_get()
                fb.clear(color=(0.0, 0.0, 0.0, 1.0))
                with gpu.matrix.push_pop():
                    gpu.matrix.load_matrix(Matrix.Identity(4))
                    gpu.matrix.load_projection_matrix(
                        Matrix.Translation((-1.0, -1.0, 0.0))
                        @ Matrix.Diagonal((2.0 / w, 2.0 / (h * n), 1.0, 1.0)))
                    gpu.state.blend_set('ALPHA')
                    blf.size(font_id, size_px)
                    blf.color(font_id, 1.0, 1.0, 1.0, 1.0)
                    for i, t in enumerate(texts):   # band i from the top; GL y from the bottom
                        blf.position(font_id, pen[0], (n - 1 - i) * h + (h - 1 - pen[1]), 0)
                        blf.draw(font_id, t)
                    gpu.state.blend_set('NONE')
                img = _buffer_array(fb.read_color(0, 0, w, h * n, 4, 0, 'FLOAT'))
        finally:
            off.free()
        return img[::-1, :, 0].astype(float).reshape(n, h, w)

    return render


def ui_text_size(preferences):
    """The pixel size Blender draws widget text at: the style's points times the UI scale."""
    return preferences.ui_styles[0].widget.points * preferences.system.ui_scale
