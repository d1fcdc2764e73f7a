// The episode page's viewer: decodes the runs' packed episodes (swarm-bench/src/viz/page/codec.rs
// documents the layout), draws the arena, plays and scrubs it and shows what a clicked agent
// sensed. It computes no pooling numbers itself: the shares come from the Rust run.
"use strict";

const PALETTE = {
  table: "rgb(246,244,238)", wall: "rgb(60,60,60)", kilobot: "rgb(150,160,175)",
  heading: "rgb(20,20,20)",
  objects: ["rgb(222,110,60)", "rgb(70,120,200)", "rgb(90,170,90)", "rgb(160,100,180)"],
};
const RUN_COLOURS = ["#1f77b4", "#d62728"];
const ARENA_PX = 480;
const TRAIL_STEPS = 120;
// positions are stored from -POSITION_RANGE m (codec.rs)
const POSITION_RANGE = 0.6;

async function inflate(b64) {
  const bytes = Uint8Array.from(atob(b64), (c) => c.charCodeAt(0));
  const stream = new Blob([bytes]).stream().pipeThrough(new DecompressionStream("deflate"));
  return new DataView(await new Response(stream).arrayBuffer());
}

function decode(dv, scene) {
  let at = 0;
  const u8 = () => dv.getUint8(at++);
  const u16 = () => { const v = dv.getUint16(at, true); at += 2; return v; };
  const u32 = () => { const v = dv.getUint32(at, true); at += 4; return v; };
  const f32 = () => { const v = dv.getFloat32(at, true); at += 4; return v; };
  const magic = String.fromCharCode(u8(), u8(), u8(), u8());
  if (magic !== "SBEP" || u8() !== 1) throw new Error("not episode data of format 1");
  const steps = u32(), agents = u16(), objects = u16(), flags = u8();
  const shares = [u8(), u8()];
  const [qPos, qAngle, qDist, qShare] = scene.quantisation;
  const bodies = agents + objects;
  const poses = new Float32Array((steps + 1) * bodies * 3);
  const last = new Uint16Array(bodies * 3);
  for (let f = 0; f <= steps; f++) {
    for (let b = 0; b < bodies * 3; b++) {
      last[b] = (last[b] + u16()) & 0xffff;
      const k = b % 3;
      poses[f * bodies * 3 + b] = k === 2 ? last[b] * qAngle : -POSITION_RANGE + last[b] * qPos;
    }
  }
  const rewards = Array.from({ length: steps }, f32);
  const metric = Array.from({ length: steps + 1 }, f32);
  let actions = null, views = null;
  if (flags & 1) {
    actions = Array.from({ length: steps * agents }, () => [f32(), f32()]);
    // plane after plane (codec.rs): counts, bodies, distances, bearings, shares
    const slots = steps * agents * 2;
    const counts = Array.from({ length: slots }, u16);
    const sets = counts.map((n) => Array.from({ length: n }, () => ({ body: u16() })));
    sets.forEach((set) => set.forEach((e) => { e.r = u16() * qDist; }));
    sets.forEach((set) => set.forEach((e) => {
      const a = u16();
      e.bearing = a === 0xffff ? null : a * qAngle;
    }));
    sets.forEach((set, i) => set.forEach((e) => {
      e.shares = Array.from({ length: shares[i % 2] }, () => u8() * qShare);
    }));
    views = Array.from({ length: steps * agents }, (_, v) => [sets[2 * v], sets[2 * v + 1]]);
  }
  if (at !== dv.byteLength) throw new Error("trailing bytes in the episode data");
  return { steps, agents, objects, bodies, poses, rewards, metric, actions, views };
}

class Viewer {
  constructor(scene, runs) {
    this.scene = scene;
    this.runs = runs;
    this.t = 0;
    this.playing = false;
    this.speed = 1;
    this.selected = null;
    this.weigh = [0, 0];
    this.canvases = [];
    const stage = document.getElementById("stage");
    runs.forEach((run, k) => {
      const fig = document.createElement("figure");
      const cap = document.createElement("figcaption");
      cap.textContent = run.info.label;
      cap.style.color = runs.length > 1 ? RUN_COLOURS[k] : "";
      const c = document.createElement("canvas");
      c.className = "arena";
      c.id = "arena-" + k;
      const dpr = window.devicePixelRatio || 1;
      c.width = ARENA_PX * dpr;
      c.height = ARENA_PX * dpr;
      c.addEventListener("click", (ev) => this.click(ev, k));
      fig.append(cap, c);
      stage.append(fig);
      this.canvases.push(c);
    });
    const timeline = document.getElementById("timeline");
    timeline.max = String(scene.steps);
    timeline.addEventListener("input", () => this.go(Number(timeline.value)));
    document.getElementById("play").addEventListener("click", () => this.toggle());
    document.getElementById("back").addEventListener("click", () => this.stepBy(-1));
    document.getElementById("forward").addEventListener("click", () => this.stepBy(1));
    document.getElementById("speed").addEventListener("change", (ev) => {
      this.speed = Number(ev.target.value);
    });
    document.getElementById("trails").addEventListener("change", () => this.draw());
    document.getElementById("weigh").addEventListener("change", (ev) => {
      const [s, p] = ev.target.value.split(":").map(Number);
      this.weigh = [s, p];
      this.draw();
    });
    document.getElementById("chart").addEventListener("click", (ev) => {
      const r = ev.target.getBoundingClientRect();
      const x = (ev.clientX - r.left - 50) / (r.width - 60);
      this.go(Math.round(Math.min(Math.max(x, 0), 1) * scene.steps));
    });
    document.addEventListener("keydown", (ev) => {
      if (ev.target.tagName === "SELECT" || ev.target.type === "range") return;
      if (ev.key === " ") { ev.preventDefault(); this.toggle(); }
      else if (ev.key === "ArrowRight") { ev.preventDefault(); this.stepBy(1); }
      else if (ev.key === "ArrowLeft") { ev.preventDefault(); this.stepBy(-1); }
    });
    if (scene.notice) {
      const n = document.getElementById("notice");
      n.textContent = scene.notice;
      n.hidden = false;
    }
    this.draw();
  }

  /// World (m) to canvas pixels (CSS px).
  toPx(x, y) {
    const h = this.scene.arena_half;
    return [(x + h) / (2 * h) * ARENA_PX, (h - y) / (2 * h) * ARENA_PX];
  }

  pose(run, t, b) {
    const i = (t * run.ep.bodies + b) * 3;
    return [run.ep.poses[i], run.ep.poses[i + 1], run.ep.poses[i + 2]];
  }

  go(t) {
    this.t = Math.min(Math.max(Math.round(t), 0), this.scene.steps);
    this.draw();
  }

  stepBy(d) {
    this.pause();
    this.go(this.t + d);
  }

  toggle() { if (this.playing) this.pause(); else this.play(); }

  pause() {
    this.playing = false;
    document.getElementById("play").textContent = "play";
  }

  play() {
    if (this.t >= this.scene.steps) this.t = 0;
    this.playing = true;
    document.getElementById("play").textContent = "pause";
    let last = performance.now(), carry = 0;
    const tick = (now) => {
      if (!this.playing) return;
      carry += (now - last) / 1000 * this.scene.steps_per_second * this.speed;
      last = now;
      const whole = Math.floor(carry);
      if (whole > 0) {
        carry -= whole;
        this.go(this.t + whole);
      }
      if (this.t >= this.scene.steps) { this.pause(); return; }
      requestAnimationFrame(tick);
    };
    requestAnimationFrame(tick);
  }

  click(ev, k) {
    const r = ev.target.getBoundingClientRect();
    const [px, py] = [ev.clientX - r.left, ev.clientY - r.top];
    const run = this.runs[k];
    let best = null, bestD = Infinity;
    for (let a = 0; a < run.ep.agents; a++) {
      const [x, y] = this.toPx(...this.pose(run, this.t, a));
      const d = Math.hypot(x - px, y - py);
      if (d < bestD) { bestD = d; best = a; }
    }
    const radius = this.scene.agent_radius / (2 * this.scene.arena_half) * ARENA_PX;
    this.selected = bestD <= 2 * radius ? best : null;
    this.draw();
  }

  draw() {
    document.getElementById("timeline").value = String(this.t);
    document.getElementById("step-label").textContent =
      "step " + this.t + " / " + this.scene.steps;
    this.runs.forEach((run, k) => this.drawArena(run, this.canvases[k]));
    this.drawChart();
    this.drawPanel();
  }

  drawArena(run, canvas) {
    const g = canvas.getContext("2d");
    const dpr = canvas.width / ARENA_PX;
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.fillStyle = PALETTE.table;
    g.fillRect(0, 0, ARENA_PX, ARENA_PX);
    const scale = ARENA_PX / (2 * this.scene.arena_half);
    const ep = run.ep, t = this.t;
    if (document.getElementById("trails").checked) {
      g.lineWidth = 1;
      for (let a = 0; a < ep.agents; a++) {
        g.strokeStyle = "rgba(90,100,120,0.45)";
        g.beginPath();
        for (let s = Math.max(0, t - TRAIL_STEPS); s <= t; s++) {
          const [x, y] = this.toPx(...this.pose(run, s, a));
          if (s === Math.max(0, t - TRAIL_STEPS)) g.moveTo(x, y); else g.lineTo(x, y);
        }
        g.stroke();
      }
    }
    this.scene.objects.forEach((shape, o) => {
      const [x, y, th] = this.pose(run, t, ep.agents + o);
      const [px, py] = this.toPx(x, y);
      g.save();
      g.translate(px, py);
      g.rotate(-th);
      g.fillStyle = PALETTE.objects[shape.kind % 4];
      for (const poly of shape.outline) {
        g.beginPath();
        poly.forEach(([u, v], i) => {
          if (i) g.lineTo(u * scale, -v * scale); else g.moveTo(u * scale, -v * scale);
        });
        g.closePath();
        g.fill();
      }
      g.restore();
    });
    const view = this.view(run);
    if (view) this.drawSensing(g, run, view, scale);
    const r = this.scene.agent_radius * scale;
    for (let a = 0; a < ep.agents; a++) {
      const [x, y, th] = this.pose(run, t, a);
      const [px, py] = this.toPx(x, y);
      g.fillStyle = PALETTE.kilobot;
      g.beginPath();
      g.arc(px, py, r, 0, 2 * Math.PI);
      g.fill();
      g.strokeStyle = PALETTE.heading;
      g.lineWidth = Math.max(1, 0.44 * r);
      g.beginPath();
      g.moveTo(px, py);
      g.lineTo(px + 0.95 * r * Math.cos(th), py - 0.95 * r * Math.sin(th));
      g.stroke();
      if (a === this.selected) {
        g.strokeStyle = "#000";
        g.lineWidth = 2;
        g.beginPath();
        g.arc(px, py, r + 3, 0, 2 * Math.PI);
        g.stroke();
      }
    }
    g.strokeStyle = PALETTE.wall;
    g.lineWidth = 4;
    g.strokeRect(2, 2, ARENA_PX - 4, ARENA_PX - 4);
  }

  /// The selected agent's view at the current step (the last step's at the episode's end).
  view(run) {
    if (this.selected === null || !run.ep.views) return null;
    const t = Math.min(this.t, this.scene.steps - 1);
    return run.ep.views[t * run.ep.agents + this.selected];
  }

  /// Where an element was sensed: along its sensed bearing, or at the body when only the
  /// distance is sensed.
  sensedAt(run, s, e, t) {
    const [x, y, th] = this.pose(run, t, this.selected);
    if (e.bearing === null) return this.pose(run, t, s === 0 ? e.body : run.ep.agents + e.body);
    return [x + e.r * Math.cos(th + e.bearing), y + e.r * Math.sin(th + e.bearing)];
  }

  drawSensing(g, run, view, scale) {
    const t = Math.min(this.t, this.scene.steps - 1);
    const [x, y] = this.pose(run, t, this.selected);
    const [px, py] = this.toPx(x, y);
    if (this.scene.sensing_range) {
      g.setLineDash([4, 4]);
      g.strokeStyle = "rgba(0,0,0,0.5)";
      g.lineWidth = 1;
      g.beginPath();
      g.arc(px, py, this.scene.sensing_range * scale, 0, 2 * Math.PI);
      g.stroke();
      g.setLineDash([]);
    }
    view.forEach((set, s) => {
      set.forEach((e) => {
        const [qx, qy] = this.toPx(...this.sensedAt(run, s, e, t));
        // the chosen pooling for its set, the first pooling for the other set
        const w = e.shares.length ? e.shares[s === this.weigh[0] ? this.weigh[1] : 0] : null;
        g.strokeStyle = s === 0 ? "rgba(40,90,160,0.8)" : "rgba(200,90,30,0.8)";
        g.lineWidth = w === null ? 1 : 1 + 9 * w;
        g.beginPath();
        g.moveTo(px, py);
        g.lineTo(qx, qy);
        g.stroke();
        g.beginPath();
        g.arc(qx, qy, 3, 0, 2 * Math.PI);
        g.stroke();
      });
    });
  }

  drawChart() {
    const c = document.getElementById("chart");
    const g = c.getContext("2d");
    const [W, H] = [c.width, c.height];
    g.clearRect(0, 0, W, H);
    const left = 50, width = W - 60, plots = [["reward per step", "rewards"],
      [this.scene.metric, "metric"]];
    plots.forEach(([name, key], p) => {
      const top = 10 + p * (H / 2), h = H / 2 - 30;
      const all = this.runs.flatMap((r) => r.ep[key]);
      let lo = Math.min(...all), hi = Math.max(...all);
      if (hi - lo < 1e-9) { hi += 1e-3; lo -= 1e-3; }
      g.fillStyle = "#444";
      g.font = "11px sans-serif";
      g.fillText(name, left, top + 2);
      g.fillText(String(Number(hi.toPrecision(3))), 2, top + 12);
      g.fillText(String(Number(lo.toPrecision(3))), 2, top + h);
      this.runs.forEach((run, k) => {
        const v = run.ep[key];
        g.strokeStyle = RUN_COLOURS[k];
        g.lineWidth = 1;
        g.beginPath();
        v.forEach((y, i) => {
          const px = left + (i + (key === "rewards" ? 1 : 0)) / this.scene.steps * width;
          const py = top + 8 + (1 - (y - lo) / (hi - lo)) * (h - 8);
          if (i) g.lineTo(px, py); else g.moveTo(px, py);
        });
        g.stroke();
      });
    });
    const cx = left + this.t / this.scene.steps * width;
    g.strokeStyle = "#000";
    g.beginPath();
    g.moveTo(cx, 4);
    g.lineTo(cx, H - 4);
    g.stroke();
  }

  drawPanel() {
    const panel = document.getElementById("panel");
    if (this.selected === null) { panel.hidden = true; return; }
    panel.hidden = false;
    const a = this.selected, run = this.runs[0];
    const t = Math.min(this.t, this.scene.steps - 1);
    const [x, y, th] = this.pose(run, this.t, a);
    document.getElementById("panel-title").textContent = "agent " + a + ", step " + this.t;
    document.getElementById("panel-pose").textContent =
      "at (" + x.toFixed(3) + ", " + y.toFixed(3) + ") m, heading " +
      (th * 180 / Math.PI).toFixed(0) + "°";
    const sets = document.getElementById("panel-sets");
    sets.replaceChildren();
    const act = [];
    const weigh = document.getElementById("weigh");
    const options = [];
    this.runs.forEach((r, k) => {
      if (!r.ep.views) return;
      const action = r.ep.actions[t * r.ep.agents + a];
      act.push((this.runs.length > 1 ? r.info.label + ": " : "") + "action (" +
        action.map((v) => v.toFixed(3)).join(", ") + ")" +
        (this.t === this.scene.steps ? " (of the last step)" : ""));
      const view = r.ep.views[t * r.ep.agents + a];
      view.forEach((set, s) => {
        const info = r.info.sets[s] || { name: ["agents", "objects"][s], poolings: [] };
        if (k === 0) info.poolings.forEach((p, i) => options.push([s + ":" + i, info.name + " " + p]));
        const h = document.createElement("h2");
        h.textContent = (this.runs.length > 1 ? r.info.label + ", " : "") + info.name + " set: " +
          set.length + " sensed" + (info.poolings.length ? "" : " (no pooling: sensing only)");
        const table = document.createElement("table");
        const head = ["body", "distance (m)", "bearing (°)"].concat(
          info.poolings.map((p) => p + " share"));
        table.insertRow().append(...head.map((txt) => {
          const th = document.createElement("th"); th.textContent = txt; return th;
        }));
        set.forEach((e) => {
          const row = table.insertRow();
          const cells = [String(e.body), e.r.toFixed(3),
            e.bearing === null ? "-" : (e.bearing * 180 / Math.PI).toFixed(0)]
            .concat(e.shares.map((w) => (100 * w).toFixed(1) + "%"));
          cells.forEach((txt) => { row.insertCell().textContent = txt; });
        });
        sets.append(h, table);
      });
    });
    document.getElementById("panel-action").textContent = act.join("; ") ||
      "this page holds no inspection data";
    const key = options.map((o) => o[0]).join();
    if (weigh.dataset.key !== key) {
      weigh.replaceChildren(...options.map(([v, txt]) => new Option(txt, v)));
      weigh.dataset.key = key;
      if (options.length) this.weigh = options[0][0].split(":").map(Number);
    }
    document.getElementById("weigh-label").hidden = options.length === 0;
  }
}

(async () => {
  const data = JSON.parse(document.getElementById("episode-data").textContent);
  const runs = [];
  for (const info of data.runs) runs.push({ info, ep: decode(await inflate(info.data), data.scene) });
  window.viewer = new Viewer(data.scene, runs);
  document.body.dataset.ready = "true";
})();
