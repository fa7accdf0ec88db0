// Text in VR: 2-D canvas drawing with the vendored Inter font, shown as a CanvasTexture
// on a plane (the project's text approach; see docs/participant-client.md). A Panel is a
// canvas with buttons; each button is also an invisible mesh the pointer rays can hit.
import * as THREE from 'three';

// The page's import map says where the vendored fonts are ("xvr-fonts/": the folder under
// its content-hashed name, cached for good); without one, the plain folder beside js/.
const FONT_FILES = { 400: 'inter-latin-400-normal.woff2', 600: 'inter-latin-600-normal.woff2' };
export const FONT = 'Inter, system-ui, sans-serif';

function fontUrl(file) {
  try {
    return import.meta.resolve(`xvr-fonts/${file}`);
  } catch {
    return new URL(`../vendor/fonts/${file}`, import.meta.url).href;
  }
}

/** Load Inter from our own origin before any text is drawn (the 2-D page's too). */
export async function loadFonts() {
  if (typeof FontFace === 'undefined') return;
  const faces = Object.entries(FONT_FILES).map(
    ([weight, file]) => new FontFace('Inter', `url(${fontUrl(file)})`, { weight: String(weight) }),
  );
  await Promise.all(
    faces.map((face) =>
      face.load().then(
        (loaded) => document.fonts.add(loaded),
        () => null,
      ),
    ),
  );
}

/** Break `text` into lines that fit `width` pixels in the context's current font. */
export function wrapLines(ctx, text, width) {
  const lines = [];
  for (const paragraph of String(text).split('\n')) {
    let line = '';
    for (const word of paragraph.split(/\s+/)) {
      const attempt = line ? `${line} ${word}` : word;
      if (ctx.measureText(attempt).width > width && line) {
        lines.push(line);
        line = word;
      } else {
        line = attempt;
      }
    }
    lines.push(line);
  }
  return lines;
}

const COLORS = {
  bg: '#1f2a37',
  card: '#ffffff',
  ink: '#e8edf3',
  muted: '#b8c3d1',
  button: '#3b4f66',
  buttonHover: '#52698a',
  accent: '#2563eb',
  accentHover: '#3b82f6',
  ok: '#15803d',
  warn: '#b45309',
  bad: '#b91c1c',
  selected: '#f59e0b',
};

/**
 * A flat panel of `widthM` metres with a canvas of `px` pixels per metre. `draw(spec)`
 * repaints it from {title, body, buttons: [{id, label, sub, x, y, w, h, style}], footer};
 * button rects are in canvas pixels.
 */
export class Panel {
  constructor(widthM, heightM, pxPerM = 800) {
    this.widthM = widthM;
    this.heightM = heightM;
    this.canvas = document.createElement('canvas');
    this.canvas.width = Math.round(widthM * pxPerM);
    this.canvas.height = Math.round(heightM * pxPerM);
    this.ctx = this.canvas.getContext('2d');
    this.texture = new THREE.CanvasTexture(this.canvas);
    this.texture.colorSpace = THREE.SRGBColorSpace;
    this.texture.anisotropy = 4;
    this.mesh = new THREE.Mesh(
      new THREE.PlaneGeometry(widthM, heightM),
      new THREE.MeshBasicMaterial({ map: this.texture, transparent: true, toneMapped: false, depthTest: false }),
    );
    this.mesh.renderOrder = 10;
    this.group = new THREE.Group();
    this.group.add(this.mesh);
    this.hitMeshes = new Map();
    this.hover = null;
    this.spec = null;
    this.hitMaterial = new THREE.MeshBasicMaterial({ transparent: true, opacity: 0, depthWrite: false, colorWrite: false });
  }

  draw(spec) {
    this.spec = spec;
    const { ctx, canvas } = this;
    const W = canvas.width;
    const H = canvas.height;
    ctx.clearRect(0, 0, W, H);
    ctx.fillStyle = spec.background ?? COLORS.bg;
    roundRect(ctx, 0, 0, W, H, 28);
    ctx.globalAlpha = spec.opacity ?? 0.94;
    ctx.fill();
    ctx.globalAlpha = 1;
    const pad = 48;
    let y = pad;
    if (spec.kicker) {
      ctx.fillStyle = spec.kickerColor ?? COLORS.muted;
      ctx.font = `600 30px ${FONT}`;
      ctx.textBaseline = 'top';
      ctx.fillText(spec.kicker.toUpperCase(), pad, y);
      y += 46;
    }
    if (spec.title) {
      ctx.fillStyle = '#ffffff';
      ctx.font = `600 ${spec.titleSize ?? 56}px ${FONT}`;
      ctx.textBaseline = 'top';
      for (const line of wrapLines(ctx, spec.title, W - 2 * pad)) {
        ctx.fillText(line, pad, y);
        y += (spec.titleSize ?? 56) * 1.2;
      }
      y += 16;
    }
    if (spec.body) {
      ctx.fillStyle = COLORS.ink;
      const size = spec.bodySize ?? 34;
      ctx.font = `400 ${size}px ${FONT}`;
      for (const line of wrapLines(ctx, spec.body, W - 2 * pad)) {
        ctx.fillText(line, pad, y);
        y += size * 1.4;
      }
    }
    if (spec.footer) {
      ctx.fillStyle = COLORS.muted;
      ctx.font = `400 26px ${FONT}`;
      ctx.fillText(spec.footer, pad, H - pad - 26);
    }
    for (const button of spec.buttons ?? []) this.drawButton(button);
    this.texture.needsUpdate = true;
    this.syncHitMeshes(spec.buttons ?? []);
  }

  drawButton(b) {
    const { ctx } = this;
    const hovered = this.hover === b.id;
    const base = b.style === 'primary' ? COLORS.accent : b.style === 'selected' ? COLORS.selected : COLORS.button;
    const hover = b.style === 'primary' ? COLORS.accentHover : COLORS.buttonHover;
    ctx.fillStyle = hovered ? hover : base;
    roundRect(ctx, b.x, b.y, b.w, b.h, 16);
    ctx.fill();
    if (hovered) {
      ctx.lineWidth = 5;
      ctx.strokeStyle = '#ffffff';
      ctx.stroke();
    }
    ctx.fillStyle = '#ffffff';
    ctx.textAlign = 'center';
    ctx.textBaseline = 'middle';
    const size = b.size ?? 38;
    ctx.font = `600 ${size}px ${FONT}`;
    const labelY = b.sub ? b.y + b.h * 0.36 : b.y + b.h / 2;
    ctx.fillText(b.label, b.x + b.w / 2, labelY);
    if (b.sub) {
      ctx.font = `400 ${b.subSize ?? 22}px ${FONT}`;
      const lines = wrapLines(ctx, b.sub, b.w - 12);
      lines.forEach((line, i) => ctx.fillText(line, b.x + b.w / 2, b.y + b.h * 0.66 + i * 26));
    }
    ctx.textAlign = 'left';
    ctx.textBaseline = 'top';
  }

  /** One invisible plane per button (kept between repaints), for pointing and targets(). */
  syncHitMeshes(buttons) {
    const wanted = new Set(buttons.map((b) => b.id));
    for (const [id, mesh] of this.hitMeshes) {
      if (!wanted.has(id)) {
        this.group.remove(mesh);
        mesh.geometry.dispose();
        this.hitMeshes.delete(id);
      }
    }
    const sx = this.widthM / this.canvas.width;
    const sy = this.heightM / this.canvas.height;
    for (const b of buttons) {
      let mesh = this.hitMeshes.get(b.id);
      if (!mesh) {
        mesh = new THREE.Mesh(new THREE.PlaneGeometry(1, 1), this.hitMaterial);
        mesh.userData = { kind: 'button', id: b.id };
        this.group.add(mesh);
        this.hitMeshes.set(b.id, mesh);
      }
      mesh.scale.set(b.w * sx, b.h * sy, 1);
      mesh.position.set((b.x + b.w / 2) * sx - this.widthM / 2, this.heightM / 2 - (b.y + b.h / 2) * sy, 0.002);
    }
  }

  /** The button drawn at canvas pixel (u, v), or null (the panel drawn flat, as on a page). */
  buttonAt(u, v) {
    const button = (this.spec?.buttons ?? []).find((b) => u >= b.x && u <= b.x + b.w && v >= b.y && v <= b.y + b.h);
    return button ? button.id : null;
  }

  /** The ids of the buttons drawn now. */
  buttonIds() {
    return (this.spec?.buttons ?? []).map((b) => b.id);
  }

  /** The middle of button `id` in canvas pixels, or null. */
  buttonMiddle(id) {
    const b = (this.spec?.buttons ?? []).find((button) => button.id === id);
    return b ? { u: b.x + b.w / 2, v: b.y + b.h / 2 } : null;
  }

  setHover(id) {
    if (this.hover === id) return;
    this.hover = id;
    if (this.spec) this.draw(this.spec);
  }
}

/** A canvas-texture sprite with a short label (rank numbers, the stop sign's word). */
export function labelTexture(text, { bg = '#f59e0b', fg = '#111827', size = 256, shape = 'circle' } = {}) {
  const canvas = document.createElement('canvas');
  canvas.width = size;
  canvas.height = size;
  const ctx = canvas.getContext('2d');
  ctx.fillStyle = bg;
  if (shape === 'octagon') {
    ctx.beginPath();
    for (let i = 0; i < 8; i += 1) {
      const a = Math.PI / 8 + (i * Math.PI) / 4;
      const px = size / 2 + (size / 2 - 4) * Math.cos(a);
      const py = size / 2 + (size / 2 - 4) * Math.sin(a);
      if (i === 0) ctx.moveTo(px, py);
      else ctx.lineTo(px, py);
    }
    ctx.closePath();
    ctx.fill();
    ctx.lineWidth = size * 0.04;
    ctx.strokeStyle = '#ffffff';
    ctx.stroke();
  } else {
    ctx.beginPath();
    ctx.arc(size / 2, size / 2, size / 2 - 6, 0, 2 * Math.PI);
    ctx.fill();
    ctx.lineWidth = size * 0.05;
    ctx.strokeStyle = '#ffffff';
    ctx.stroke();
  }
  ctx.fillStyle = fg;
  ctx.textAlign = 'center';
  ctx.textBaseline = 'middle';
  ctx.font = `600 ${shape === 'octagon' ? size * 0.3 : size * 0.58}px ${FONT}`;
  ctx.fillText(text, size / 2, size / 2 + size * 0.03);
  const texture = new THREE.CanvasTexture(canvas);
  texture.colorSpace = THREE.SRGBColorSpace;
  return texture;
}

function roundRect(ctx, x, y, w, h, r) {
  ctx.beginPath();
  ctx.moveTo(x + r, y);
  ctx.arcTo(x + w, y, x + w, y + h, r);
  ctx.arcTo(x + w, y + h, x, y + h, r);
  ctx.arcTo(x, y + h, x, y, r);
  ctx.arcTo(x, y, x + w, y, r);
  ctx.closePath();
}
