//! The heads-up display: DOM over the canvas for what must stay crisp and readable — the north
//! arrow, a metric scale bar, the site origin in WGS84, a message line (context loss, errors) and
//! text labels pinned to 3D points (object ids, camera names, measurements).
//!
//! Text is HTML rather than GL so it is sharp at any devicePixelRatio, selectable and styleable by
//! the page: every element has an `st-` class, and the default rules are injected once with the
//! lowest specificity so the page's stylesheet wins. Labels are pooled by key and moved with a CSS
//! transform each frame, which is cheap for the few hundred labels a site has.

import { formatLength } from './math.js';

const STYLE_ID = 'st-viewer-style';
const STYLE = `
:where(.st-hud) { position: absolute; inset: 0; pointer-events: none; overflow: hidden; font: 12px/1.3 system-ui, sans-serif; color: #e8ecef; }
:where(.st-hud-north) { position: absolute; top: 10px; right: 10px; width: 44px; height: 44px; }
:where(.st-hud-scale) { position: absolute; left: 12px; bottom: 12px; }
:where(.st-hud-scale-bar) { height: 6px; border: 2px solid #e8ecef; border-top: none; box-sizing: border-box; }
:where(.st-hud-origin) { position: absolute; right: 12px; bottom: 10px; text-align: right; text-shadow: 0 1px 2px #000; }
:where(.st-hud-message) { position: absolute; left: 50%; top: 40%; transform: translate(-50%, -50%); padding: .6em 1em; background: rgba(20, 22, 25, .85); border: 1px solid #566; border-radius: 4px; font-size: 14px; }
:where(.st-label) { position: absolute; left: 0; top: 0; white-space: nowrap; padding: 0 4px; border-radius: 3px; background: rgba(16, 18, 21, .7); will-change: transform; }
:where(.st-label-flagged) { font-style: italic; border: 1px dashed currentColor; }
:where(.st-label-camera) { opacity: .85; }
:where(.st-label-measure) { font-weight: 600; color: #fff; background: rgba(16, 18, 21, .85); }
`;

/** WGS84 degrees as `51.5007292° N`-style text. */
function degrees(value, positive, negative) {
  return `${Math.abs(value).toFixed(7)}° ${value >= 0 ? positive : negative}`;
}

export function formatOrigin(origin) {
  if (!origin || ![origin.lat, origin.lon, origin.h].every(Number.isFinite)) return '';
  return `origin ${degrees(origin.lat, 'N', 'S')}, ${degrees(origin.lon, 'E', 'W')}, h ${origin.h.toFixed(2)} m (WGS84)`;
}

/** Labels drawn whatever overlaps them: what the user asked for (a measurement) and the few cameras. */
const ALWAYS = /st-label-(measure|camera)/;

/**
 * The labels to show when they would overlap: measurements and cameras always, then the others in
 * the order given, each only if its box is clear of those already placed. A busy site otherwise
 * buries its markers under unreadable stacks of ids; the marker of a thinned label is still drawn.
 * Boxes are estimated from the text length (7 px per character, 16 px tall, anchored bottom-centre
 * as the HUD places them) so thinning needs no layout pass.
 */
export function thinLabels(labels) {
  const box = (l) => {
    const w = 7 * String(l.text).length + 8;
    return [l.x - w / 2, l.y - 16, l.x + w / 2, l.y];
  };
  const placed = [];
  const kept = new Set();
  const overlaps = (b) => placed.some((p) => b[0] < p[2] && p[0] < b[2] && b[1] < p[3] && p[1] < b[3]);
  for (const l of labels) {
    if (!ALWAYS.test(l.className || '')) continue;
    placed.push(box(l));
    kept.add(l);
  }
  for (const l of labels) {
    if (kept.has(l)) continue;
    const b = box(l);
    if (overlaps(b)) continue;
    placed.push(b);
    kept.add(l);
  }
  return labels.filter((l) => kept.has(l));
}

export class Hud {
  /** `element`: a positioned element covering the canvas, or null for no HUD. */
  constructor(element) {
    this.root = element ?? null;
    this.labels = new Map(); // key -> element
    if (!this.root) return;
    const doc = this.root.ownerDocument;
    if (!doc.getElementById(STYLE_ID)) {
      const style = doc.createElement('style');
      style.id = STYLE_ID;
      style.textContent = STYLE;
      doc.head.prepend(style);
    }
    this.root.classList.add('st-hud');
    const make = (cls, parent = this.root, tag = 'div') => {
      const el = doc.createElement(tag);
      el.className = cls;
      parent.append(el);
      return el;
    };
    this.north = make('st-hud-north');
    this.north.innerHTML = `<svg viewBox="-22 -22 44 44" width="44" height="44" aria-label="north">
      <circle r="20" fill="rgba(16,18,21,.6)" stroke="#8a949c" stroke-width="1"/>
      <g class="st-hud-north-needle"><path d="M0 -15 L6 4 L0 1 L-6 4 Z" fill="#e8ecef"/><path d="M0 15 L6 4 L0 1 L-6 4 Z" fill="#5b6672"/>
      <text y="-5" x="9" font-size="9" fill="#e8ecef" font-family="system-ui, sans-serif">N</text></g></svg>`;
    this.needle = this.north.querySelector('.st-hud-north-needle');
    this.scale = make('st-hud-scale');
    this.scaleText = make('st-hud-scale-text', this.scale);
    this.scaleBar = make('st-hud-scale-bar', this.scale);
    this.origin = make('st-hud-origin');
    this.message = make('st-hud-message');
    this.message.hidden = true;
    this.labelLayer = make('st-hud-labels');
  }

  /** North is `angle` radians clockwise from screen up. */
  setNorth(angle) {
    this.needle?.setAttribute('transform', `rotate(${((angle * 180) / Math.PI).toFixed(2)})`);
  }

  /** A bar of `pixels` CSS pixels standing for `metres`; hidden when `metres` is 0. */
  setScale(metres, pixels) {
    if (!this.root) return;
    this.scale.hidden = !(metres > 0);
    this.scaleText.textContent = metres > 0 ? formatLength(metres) : '';
    this.scaleBar.style.width = `${Math.round(pixels)}px`;
  }

  setOrigin(origin) {
    if (this.root) this.origin.textContent = formatOrigin(origin);
  }

  setMessage(text) {
    if (!this.root) return;
    this.message.hidden = !text;
    this.message.textContent = text ?? '';
  }

  /** Shows exactly `labels` (`[{key, text, x, y, color, className}]`, x/y in CSS px from the HUD's
   *  top-left corner); labels not listed are removed. */
  setLabels(labels) {
    if (!this.root) return;
    const keep = new Set();
    for (const l of labels) {
      keep.add(l.key);
      let el = this.labels.get(l.key);
      if (!el) {
        el = this.root.ownerDocument.createElement('div');
        this.labelLayer.append(el);
        this.labels.set(l.key, el);
      }
      if (el.textContent !== l.text) el.textContent = l.text;
      if (el.className !== l.className) el.className = l.className;
      if (l.color && el.dataset.color !== l.color) {
        el.style.color = l.color;
        el.dataset.color = l.color;
      }
      el.style.transform = `translate(${Math.round(l.x)}px, ${Math.round(l.y)}px) translate(-50%, -100%)`;
    }
    for (const [key, el] of this.labels) {
      if (!keep.has(key)) {
        el.remove();
        this.labels.delete(key);
      }
    }
  }

  dispose() {
    if (!this.root) return;
    for (const el of [this.north, this.scale, this.origin, this.message, this.labelLayer]) el.remove();
    this.root.classList.remove('st-hud');
    this.labels.clear();
  }
}
