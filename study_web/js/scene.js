// Draws a scenario (roads, lane marks, the two agents) on a canvas, and plays
// the server's frames at the display's frame rate by interpolating between
// simulation steps. World coordinates are metres with y up; a frame holds,
// per agent (robot, human), [x, y, heading].

const COLORS = {
  grass: "#7aa65a",
  road: "#5b5f66",
  floor: "#e9e6df",
  mark: "#f4f4f4",
  indoorMark: "#b9b3a6",
  robot: "#e0701a",
  human: "#1f5fbf",
  outline: "#1d232b",
};

export class Scene {
  /**
   * @param {HTMLCanvasElement} canvas
   * @param {object} scenario the server's scenario description (Scenario.to_dict)
   */
  constructor(canvas, scenario) {
    this.canvas = canvas;
    this.scenario = scenario;
    this.indoor = scenario.ground === "floor";
    this.frame = null;
  }

  /** Match the canvas's pixels to its displayed size (sharp on high-density screens). */
  fit() {
    const ratio = window.devicePixelRatio || 1;
    const width = Math.max(1, Math.round(this.canvas.clientWidth * ratio));
    const height = Math.max(1, Math.round(this.canvas.clientHeight * ratio));
    if (this.canvas.width !== width || this.canvas.height !== height) {
      this.canvas.width = width;
      this.canvas.height = height;
    }
  }

  draw(frame) {
    this.frame = frame;
    this.fit();
    const ctx = this.canvas.getContext("2d");
    const [W, H] = this.scenario.world;
    const scale = Math.min(this.canvas.width / W, this.canvas.height / H);
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = this.indoor ? COLORS.floor : COLORS.grass;
    ctx.fillRect(0, 0, this.canvas.width, this.canvas.height);
    // From here on, draw in metres with y up.
    ctx.setTransform(scale, 0, 0, -scale, 0, H * scale);
    this.drawRoads(ctx, W);
    if (frame) {
      this.drawAgent(ctx, frame[0], this.scenario.agents.robot, COLORS.robot, W);
      this.drawAgent(ctx, frame[1], this.scenario.agents.human, COLORS.human, W);
      this.drawLabel(ctx, frame[1], this.scenario.agents.human, scale, H);
    }
  }

  drawRoads(ctx, W) {
    const regions = this.scenario.drivable;
    if (!this.indoor) {
      ctx.fillStyle = COLORS.road;
      for (const r of regions) {
        const p = r.params;
        ctx.beginPath();
        if (r.kind === "rect") ctx.rect(p[0], p[1], p[2] - p[0], p[3] - p[1]);
        else ctx.arc(p[0], p[1], p[3], 0, 2 * Math.PI);
        ctx.fill();
      }
      // The roundabout's island.
      ctx.fillStyle = COLORS.grass;
      for (const r of regions.filter((r) => r.kind === "annulus")) {
        ctx.beginPath();
        ctx.arc(r.params[0], r.params[1], r.params[2], 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    ctx.strokeStyle = this.indoor ? COLORS.indoorMark : COLORS.mark;
    ctx.lineWidth = W / 300;
    for (const mark of this.scenario.lane_marks) {
      ctx.setLineDash(mark.dashed ? [W / 40, W / 40] : []);
      ctx.beginPath();
      mark.points.forEach(([x, y], i) => (i ? ctx.lineTo(x, y) : ctx.moveTo(x, y)));
      ctx.stroke();
    }
    ctx.setLineDash([]);
  }

  drawAgent(ctx, [x, y, heading], spec, color, W) {
    ctx.save();
    ctx.translate(x, y);
    ctx.rotate(heading);
    ctx.lineWidth = W / 400;
    ctx.strokeStyle = COLORS.outline;
    ctx.fillStyle = color;
    const L = spec.length;
    const B = spec.width;
    if (spec.kind === "car") {
      roundRect(ctx, -L / 2, -B / 2, L, B, B * 0.2);
      ctx.fill();
      ctx.stroke();
      // Windscreen: shows which way the car faces.
      ctx.fillStyle = "rgba(255,255,255,0.75)";
      ctx.fillRect(L * 0.12, -B * 0.38, L * 0.18, B * 0.76);
    } else {
      ctx.beginPath();
      ctx.arc(0, 0, Math.max(L, B) / 2, 0, 2 * Math.PI);
      ctx.fill();
      ctx.stroke();
    }
    ctx.restore();
  }

  drawLabel(ctx, [x, y], spec, scale, H) {
    // Text in screen pixels (not mirrored), just above the human's car.
    ctx.save();
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    const px = x * scale;
    const py = (H - y - Math.max(spec.length, spec.width) * 0.75) * scale;
    const size = Math.max(12, Math.round(this.canvas.width / 28));
    ctx.font = `700 ${size}px system-ui, sans-serif`;
    ctx.textAlign = "center";
    ctx.textBaseline = "bottom";
    ctx.lineWidth = Math.max(3, size / 5);
    ctx.strokeStyle = "#ffffff";
    ctx.fillStyle = COLORS.human;
    ctx.strokeText(carLabel, px, py);
    ctx.fillText(carLabel, px, py);
    ctx.restore();
  }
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

function lerpAngle(a, b, t) {
  let d = b - a;
  d -= 2 * Math.PI * Math.round(d / (2 * Math.PI));
  return a + d * t;
}

/** The world between two simulation steps. */
export function interpolate(frames, f) {
  const last = frames.length - 1;
  if (f >= last) return frames[last];
  const i = Math.max(0, Math.floor(f));
  const t = f - i;
  return frames[i].map((a, k) => {
    const b = frames[i + 1][k];
    return [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, lerpAngle(a[2], b[2], t)];
  });
}

let carLabel = "You"; // the word on the participant's car, in the study's language

export function setCarLabel(text) {
  carLabel = text;
}

// The tab's visibility and the window's focus, followed for the whole page: a clip
// pauses while the tab is hidden, and its quality record says for how long.
const seen = { hiddenMs: 0, hiddenSince: document.hidden ? performance.now() : null, blurs: 0, epoch: 0 };
document.addEventListener("visibilitychange", () => {
  const now = performance.now();
  if (document.hidden) seen.hiddenSince ??= now;
  else if (seen.hiddenSince !== null) {
    seen.hiddenMs += now - seen.hiddenSince;
    seen.hiddenSince = null;
  }
  seen.epoch += 1; // the next animation frame starts a new interval (no jump over the gap)
});
window.addEventListener("blur", () => (seen.blurs += 1));

function hiddenSoFar() {
  return seen.hiddenMs + (seen.hiddenSince === null ? 0 : performance.now() - seen.hiddenSince);
}

/** What a clip's playback looked like: display frame intervals, hidden time, blurs. */
export class Watch {
  constructor() {
    this.intervals = [];
    this.hiddenMs = 0;
    this.blurs = 0;
    this.replays = 0;
  }

  summary() {
    const sorted = [...this.intervals].sort((a, b) => a - b);
    const at = (q) => (sorted.length ? sorted[Math.min(sorted.length - 1, Math.floor(q * sorted.length))] : 0);
    const median = at(0.5);
    const dropped = median > 0 ? this.intervals.reduce((n, d) => n + Math.max(0, Math.round(d / median) - 1), 0) : 0;
    const round = (x) => Math.round(x * 10) / 10;
    return {
      frame_median_ms: round(median),
      frame_p95_ms: round(at(0.95)),
      frame_max_ms: round(sorted.length ? sorted[sorted.length - 1] : 0),
      dropped_frames: dropped,
      hidden_ms: round(this.hiddenMs),
      blur_events: this.blurs,
      replays: this.replays,
      viewport_w: Math.round(window.innerWidth),
      viewport_h: Math.round(window.innerHeight),
      device_pixel_ratio: window.devicePixelRatio || 1,
    };
  }
}

/**
 * Play frames spaced dt seconds apart in real time; resolves when the last is shown.
 * A later play() on the same scene stops an earlier one. Playback time stands still
 * while the tab is hidden, and goes on from there when it is shown again. With a
 * ``watch``, the display frame intervals, hidden time and window blurs are added to it.
 */
export function play(scene, frames, dt, watch = null) {
  scene.playing?.stop();
  return new Promise((resolve) => {
    const duration = (frames.length - 1) * dt * 1000;
    let elapsed = 0;
    let last = null;
    let epoch = seen.epoch;
    let handle = 0;
    const hidden0 = hiddenSoFar();
    const blurs0 = seen.blurs;
    const settle = () => {
      if (!watch) return;
      watch.hiddenMs += hiddenSoFar() - hidden0;
      watch.blurs += seen.blurs - blurs0;
    };
    const stop = () => {
      cancelAnimationFrame(handle);
      scene.playing = null;
      settle();
      resolve(false);
    };
    const tick = (now) => {
      if (epoch !== seen.epoch) {
        last = null; // the tab was hidden in between: no time passed for the clip
        epoch = seen.epoch;
      }
      if (!document.hidden) {
        if (last !== null) {
          elapsed += now - last;
          watch?.intervals.push(now - last);
        }
        last = now;
        scene.draw(interpolate(frames, elapsed / (dt * 1000)));
      }
      if (elapsed >= duration) {
        scene.playing = null;
        settle();
        resolve(true);
      } else {
        handle = requestAnimationFrame(tick);
      }
    };
    scene.playing = { stop };
    handle = requestAnimationFrame(tick);
  });
}

/** Display frames per second over ``ms`` of requestAnimationFrame (the requirements check). */
export function measureFps(ms) {
  return new Promise((resolve) => {
    let first = null;
    let frames = 0;
    const tick = (now) => {
      first ??= now;
      frames += 1;
      if (now - first >= ms) resolve(((frames - 1) * 1000) / (now - first));
      else requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  });
}
