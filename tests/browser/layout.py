"""Layout checks for the browser tests: no text drawn over other text or over a form control, no
label cut off at a plot's edge, and screenshots of a page at the two widths the lab uses."""

from __future__ import annotations

from conftest import ARTIFACTS

WIDTHS = (1400, 1000)

# Boxes of every rendered text run (a Range over each text node, so a cell's padding does not count)
# and of every form control on the page, SVG texts of the plots included; pairs that overlap by more
# than 2 px both ways are returned, except a text inside the control it belongs to. Texts of a plot
# that fall outside its SVG (clipped labels) are returned too.
_OVERLAPS_JS = """
() => {
  const root = document.getElementById('page') || document.body;
  const boxes = [];
  const visible = (el) => {
    const s = getComputedStyle(el);
    if (s.visibility === 'hidden' || s.display === 'none' || Number(s.opacity) <= 0.05) return false;
    // plotly's hover toolbar, and the body of a closed <details>, are not drawn
    if (el.closest('.modebar-container')) return false;
    const d = el.closest('details');
    return !d || d.open || !!el.closest('summary');
  };
  // what is scrolled out of a box is not drawn: clip each box by its scrolling ancestors
  const clip = (el, r) => {
    let [l, t, rt, b] = [r.left, r.top, r.right, r.bottom];
    for (let a = el.parentElement; a && a !== document.body; a = a.parentElement) {
      const o = getComputedStyle(a);
      if (o.overflowX === 'visible' && o.overflowY === 'visible') continue;
      const c = a.getBoundingClientRect();
      l = Math.max(l, c.left); t = Math.max(t, c.top); rt = Math.min(rt, c.right); b = Math.min(b, c.bottom);
    }
    return { left: l, top: t, right: rt, bottom: b, width: rt - l, height: b - t };
  };
  const walker = document.createTreeWalker(root, NodeFilter.SHOW_TEXT);
  const range = document.createRange();
  for (let n = walker.nextNode(); n; n = walker.nextNode()) {
    if (!n.textContent.trim()) continue;
    const el = n.parentElement;
    if (!el || el.closest('select, option, script, style, dialog:not([open])') || !visible(el)) continue;
    if (el.closest('svg') && el.closest('.legendtoggle, .hoverlayer, .modebar')) continue;
    range.selectNodeContents(n);
    for (const raw of range.getClientRects()) {
      const r = clip(el, raw);
      if (r.width < 1 || r.height < 1) continue;
      boxes.push({ r, el, text: n.textContent.trim().slice(0, 40), svg: el.closest('svg.main-svg') });
    }
  }
  for (const el of root.querySelectorAll('input:not([type=hidden]), select, textarea, button')) {
    if (!visible(el)) continue;
    const r = clip(el, el.getBoundingClientRect());
    if (r.width < 1 || r.height < 1) continue;
    boxes.push({ r, el, text: `<${el.tagName.toLowerCase()}#${el.id || ''}>`, control: true });
  }
  const out = [];
  for (let i = 0; i < boxes.length; i++) {
    const a = boxes[i];
    for (let j = i + 1; j < boxes.length; j++) {
      const b = boxes[j];
      if (a.el === b.el && !a.control && !b.control) continue;  // one text wrapping onto two lines
      if ((a.control && a.el.contains(b.el)) || (b.control && b.el.contains(a.el))) continue;
      const w = Math.min(a.r.right, b.r.right) - Math.max(a.r.left, b.r.left);
      const hgt = Math.min(a.r.bottom, b.r.bottom) - Math.max(a.r.top, b.r.top);
      if (w > 2 && hgt > 2) out.push(`"${a.text}" overlaps "${b.text}" (${Math.round(w)}x${Math.round(hgt)} px)`);
    }
  }
  for (const svg of root.querySelectorAll('svg.main-svg')) {
    const s = svg.getBoundingClientRect();
    for (const t of svg.querySelectorAll('text')) {
      if (!t.textContent.trim() || !visible(t) || t.closest('.hoverlayer')) continue;
      const r = t.getBoundingClientRect();
      if (r.width < 1) continue;
      if (r.left < s.left - 1 || r.right > s.right + 1 || r.top < s.top - 1 || r.bottom > s.bottom + 1) {
        out.push(`"${t.textContent.trim().slice(0, 40)}" is cut off at the edge of its plot`);
      }
    }
  }
  return out;
}
"""


def overlaps(pg) -> list[str]:
    """Text over text or over a control on the current page, and plot labels cut off."""
    return pg.evaluate(_OVERLAPS_JS)


def shots_at_widths(pg, name: str, ready) -> dict[int, list[str]]:
    """Load the page afresh at each of WIDTHS, screenshot it (``test-artifacts/<name>-<width>.png``)
    and return the overlaps found at each width; ``ready(pg)`` waits until the page is drawn."""
    ARTIFACTS.mkdir(exist_ok=True)
    found = {}
    for width in WIDTHS:
        pg.set_viewport_size({"width": width, "height": 900})
        pg.reload()
        ready(pg)
        # every plot drawn at its container's width
        pg.wait_for_function("""() => [...document.querySelectorAll('.js-plotly-plot')].every((d) => d._fullLayout
            && Math.abs(d._fullLayout.width - d.getBoundingClientRect().width) < 2)""")
        pg.screenshot(path=str(ARTIFACTS / f"{name}-{width}.png"), full_page=True)
        found[width] = overlaps(pg)
    return found
