// The in-person drive: a WebSocket to the server, which steps the world on its
// own clock; this page sends the person's controls (keyboard, or a wheel /
// gamepad through the Gamepad API) and draws the world at the display's
// frame rate, interpolating between the server's states one step behind.

import { format } from "./texts.js";
import { Scene, interpolate } from "./scene.js";

const $ = (id) => document.getElementById(id);
const KEYS = {
  up: ["ArrowUp", "w", "W"],
  down: ["ArrowDown", "s", "S"],
  left: ["ArrowLeft", "a", "A"],
  right: ["ArrowRight", "d", "D"],
};
const SEND_MS = 50; // at most 20 control messages a second
const scenes = new Map(); // setting -> its description and still, fetched once

async function scenarioOf(setting) {
  if (!scenes.has(setting)) {
    try {
      const r = await fetch(`/api/scenarios/${encodeURIComponent(setting)}`);
      if (r.ok) scenes.set(setting, await r.json());
    } catch {
      return null; // the page still works; it says "autonomous car" until it can ask again
    }
  }
  return scenes.get(setting) || null;
}

export class Drive {
  /**
   * @param {string} token the participant's token
   * @param {(state: object) => void} onState called with the participant's state after a drive
   * @param {(offline: boolean) => void} onConnection told when the connection drops and returns
   */
  constructor(token, onState, onConnection) {
    this.token = token;
    this.onState = onState;
    this.onConnection = onConnection;
    this.held = new Set();
    this.frames = [];
    this.running = false;
    this.lastSent = 0;
    this.lastControl = "";
    this.pad = null;
    this.bind();
  }

  /** The study's words for ``key``. */
  T(key, vars = {}) {
    return format(this.state?.texts, key, vars);
  }

  /** Show the drive's page; whether the person walks or drives comes from the scenario. */
  async show(state) {
    this.state = state;
    const T = (key, vars) => this.T(key, vars);
    const { step, content } = state;
    const practice = step.kind === "practice";
    const scene = await scenarioOf(content.setting);
    const scenario = scene ? scene.scenario : null;
    this.walking = scenario ? scenario.agents.human.kind !== "car" : false;
    $("drive-heading").textContent = practice
      ? T(this.walking ? "practice_crossing_heading" : "practice_drive_heading", { n: step.run + 1, runs: content.practice_runs })
      : T(this.walking ? "crossing_heading" : "drive_heading", { n: step.index + 1, of: state.trials });
    $("drive-help").textContent = T(this.walking ? "walk_help" : "drive_help");
    $("drive-status").textContent = practice ? T("practice_status", { points: content.practice_points }) : T("ready_status");
    $("drive-robot").textContent = T(this.walking ? "drone" : "robot_car");
    $("drive-start").disabled = false;
    $("drive-start").textContent = T(this.walking ? "start_crossing" : "start_driving");
    $("drive-start").focus();
    // Until the drive starts, a still of the road it will be on.
    if (scene && !this.running) new Scene($("road"), scenario).draw(scene.still);
  }

  connect() {
    return new Promise((resolve, reject) => {
      const scheme = location.protocol === "https:" ? "wss" : "ws";
      const ws = new WebSocket(`${scheme}://${location.host}/ws/p/${encodeURIComponent(this.token)}`);
      ws.onopen = () => resolve(ws);
      ws.onerror = () => reject(new Error("could not connect"));
      ws.onmessage = (event) => this.receive(JSON.parse(event.data));
      ws.onclose = () => this.closed();
    });
  }

  async begin() {
    if (this.running) return;
    $("drive-start").disabled = true;
    $("drive-result").hidden = true;
    try {
      if (!this.ws || this.ws.readyState !== WebSocket.OPEN) this.ws = await this.connect();
    } catch {
      this.onConnection(true);
      $("drive-start").disabled = false;
      return;
    }
    this.onConnection(false);
    this.ws.send(JSON.stringify({ type: "begin" }));
  }

  receive(msg) {
    if (msg.type === "start") {
      this.running = true;
      this.dt = msg.dt;
      this.frames = [msg.state];
      this.firstAt = performance.now();
      this.scene = new Scene($("road"), msg.scenario);
      $("drive-status").textContent = this.T(msg.practice ? "practice_go" : "go");
      this.lastControl = "";
      this.sendControls(true);
      requestAnimationFrame((t) => this.render(t));
    } else if (msg.type === "tick") {
      this.frames.push(msg.state);
    } else if (msg.type === "end") {
      this.running = false;
      this.showResult(msg);
    } else if (msg.type === "error") {
      $("drive-status").textContent = msg.detail;
      // A refused start (the drive runs on another page, or the server is full) may be retried.
      if (!this.running) $("drive-start").disabled = false;
    }
  }

  showResult(msg) {
    $("drive-result").hidden = false;
    const points = $("drive-points");
    points.textContent = msg.points.toFixed(1);
    points.className = `points ${msg.points >= 0 ? "gain" : "loss"}`;
    $("drive-note").textContent = msg.outcome.collision ? this.T("collided") : "";
    const next = msg.state;
    if (next.step.kind === "practice" || next.step.kind === "drive") {
      this.show(next).then(() => {
        $("drive-status").textContent = msg.practice
          ? next.step.kind === "drive"
            ? this.T("practice_done")
            : this.T("practice_again", { points: msg.points.toFixed(1) })
          : this.T("stored_next");
        $("drive-start").textContent = this.T(this.walking ? "start_next_crossing" : "start_next_drive");
      });
    }
    this.onState(next);
  }

  closed() {
    this.ws = null;
    if (this.running) {
      // The server stores the cut-short drive as incomplete and moves on; show where we are.
      this.running = false;
      this.onConnection(true);
      setTimeout(() => this.onState(null), 1000);
    }
  }

  render(now) {
    if (!this.scene) return;
    const f = (now - this.firstAt) / (this.dt * 1000) - 1; // one step behind: always two to blend
    const frame = interpolate(this.frames, Math.max(0, Math.min(f, this.frames.length - 1)));
    this.scene.draw(frame);
    const last = this.frames.length - 1;
    if (last >= 1) {
      const a = this.frames[last - 1][1];
      const b = this.frames[last][1];
      $("drive-speed").textContent = (Math.hypot(b[0] - a[0], b[1] - a[1]) / this.dt).toFixed(1);
    }
    this.pollPad();
    this.sendControls(false);
    if (this.running || f < last) requestAnimationFrame((t) => this.render(t));
  }

  controls() {
    const on = (name) => KEYS[name].some((k) => this.held.has(k));
    let c;
    if (this.walking) {
      c = { x: (on("right") ? 1 : 0) - (on("left") ? 1 : 0), y: (on("up") ? 1 : 0) - (on("down") ? 1 : 0) };
    } else {
      c = { steer: (on("left") ? 1 : 0) - (on("right") ? 1 : 0), throttle: on("up") ? 1 : 0, brake: on("down") ? 1 : 0 };
    }
    if (this.padInput) {
      if (this.walking) {
        c.x ||= this.padInput.steer * -1;
        c.y ||= this.padInput.throttle - this.padInput.brake;
      } else {
        c.steer ||= this.padInput.steer;
        c.throttle ||= this.padInput.throttle;
        c.brake ||= this.padInput.brake;
      }
    }
    return c;
  }

  sendControls(force) {
    if (!this.running || !this.ws || this.ws.readyState !== WebSocket.OPEN) return;
    const now = performance.now();
    const c = this.controls();
    const text = JSON.stringify(c);
    if (!force && (text === this.lastControl || now - this.lastSent < SEND_MS)) return;
    this.ws.send(JSON.stringify({ type: "control", ...c }));
    this.lastControl = text;
    this.lastSent = now;
  }

  // ---- wheel / gamepad ----

  pollPad() {
    const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean) : [];
    this.pad = pads[0] || null;
    if (!this.pad) {
      this.padInput = null;
      return;
    }
    const cal = loadCalibration(this.pad.id);
    const axis = (index, invert) => {
      if (index === "" || index === undefined || index === null) return null;
      const v = this.pad.axes[Number(index)] ?? 0;
      return invert ? -v : v;
    };
    const dead = (v) => (Math.abs(v) < cal.deadzone ? 0 : v);
    const pedal = (v) => (v === null ? 0 : cal.pedal_range === "full" ? (v + 1) / 2 : Math.max(0, v));
    const steer = axis(cal.steer, cal.steer_invert);
    this.padInput = {
      steer: steer === null ? 0 : -dead(steer), // right on the wheel steers right (negative)
      throttle: dead(pedal(axis(cal.throttle, cal.throttle_invert))),
      brake: dead(pedal(axis(cal.brake, cal.brake_invert))),
    };
    $("drive-device").textContent = this.T("using_device", { device: this.pad.id });
  }

  openSetup() {
    const dialog = $("setup");
    const form = $("setup-form");
    const pads = navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean) : [];
    const pad = pads[0];
    $("setup-pad").textContent = pad ? this.T("setup_device", { device: pad.id }) : this.T("setup_no_device");
    const n = pad ? pad.axes.length : 4;
    for (const name of ["steer", "throttle", "brake"]) {
      const select = form.elements[name];
      select.replaceChildren(new Option(this.T("axis_none"), ""), ...Array.from({ length: n }, (_, i) => new Option(this.T("axis_n", { n: i }), String(i))));
    }
    const cal = loadCalibration(pad?.id);
    for (const [k, v] of Object.entries(cal)) {
      const el = form.elements[k];
      if (!el) continue;
      if (el.type === "checkbox") el.checked = Boolean(v);
      else el.value = v ?? "";
    }
    const live = () => {
      const p = navigator.getGamepads ? [...navigator.getGamepads()].filter(Boolean)[0] : null;
      $("setup-axes").textContent = p ? this.T("setup_axes", { axes: p.axes.map((a, i) => `${i}: ${a.toFixed(2)}`).join(", ") }) : "";
      if (dialog.open) requestAnimationFrame(live);
    };
    form.onsubmit = () => {
      const f = form.elements;
      saveCalibration(pad?.id, {
        steer: f.steer.value, throttle: f.throttle.value, brake: f.brake.value,
        steer_invert: f.steer_invert.checked, throttle_invert: f.throttle_invert.checked,
        brake_invert: f.brake_invert.checked, pedal_range: f.pedal_range.value,
        deadzone: Number(f.deadzone.value) || 0,
      });
    };
    dialog.showModal();
    live();
  }

  bind() {
    document.addEventListener("keydown", (event) => {
      if ($("drive").hidden || event.target.closest?.("input, select, textarea, dialog")) return;
      if (event.key === "Enter" && !this.running && !$("drive-start").disabled) {
        event.preventDefault();
        this.begin();
        return;
      }
      if (Object.values(KEYS).some((keys) => keys.includes(event.key))) {
        event.preventDefault();
        if (event.repeat) return; // a held key repeats its keydown; the server has it already
        this.held.add(event.key);
        this.sendControls(true);
      }
    });
    document.addEventListener("keyup", (event) => {
      if (this.held.delete(event.key)) this.sendControls(true);
    });
    window.addEventListener("blur", () => {
      this.held.clear(); // a key released in another window must not stay pressed
      this.sendControls(true);
    });
    $("drive-start").addEventListener("click", () => this.begin());
    $("drive-setup").addEventListener("click", () => this.openSetup());
    $("setup-cancel").addEventListener("click", () => $("setup").close());
  }
}

const DEFAULT_CALIBRATION = {
  steer: "0", throttle: "", brake: "", steer_invert: false, throttle_invert: false,
  brake_invert: false, pedal_range: "full", deadzone: 0.05,
};

function loadCalibration(id) {
  try {
    return { ...DEFAULT_CALIBRATION, ...JSON.parse(localStorage.getItem(`influence-gamepad:${id}`) || "{}") };
  } catch {
    return { ...DEFAULT_CALIBRATION };
  }
}

function saveCalibration(id, calibration) {
  localStorage.setItem(`influence-gamepad:${id}`, JSON.stringify(calibration));
}
