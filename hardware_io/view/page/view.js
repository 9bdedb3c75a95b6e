// The live view's page: plots of the last seconds, the camera frame with its overlay, the
// state and the loop's figures, and the Stop button. Everything comes over one WebSocket
// (hardware_io/view/server.py says what each message holds).
"use strict";

const view = {  // what the page holds; the browser test reads it
  layout: null, data: null, plots: [], drawn: 0, drawMs: 0, fps: null, lastTime: null, frames: 0,
  frameMeta: null, frameBlob: null, state: null, closed: false, stopSent: false,
};
window.ip3dView = view;

const COLOURS = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"];
const socket = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/stream");
socket.binaryType = "arraybuffer";
let pendingFrame = null;
let dirty = false;
const taken = {records: 0, frames: 0};  // messages taken: acknowledged, so the server sends the next
function ack(kind) {
  taken[kind]++;
  if (socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify({took: kind, count: taken[kind]}));
}

socket.onmessage = (event) => {
  if (typeof event.data !== "string") { showFrame(pendingFrame, event.data).finally(() => ack("frames")); return; }
  const message = JSON.parse(event.data);
  if (message.type === "layout") setUp(message);
  else if (message.type === "records") { addRecords(message); ack("records"); }
  else if (message.type === "state") showState(message);
  else if (message.type === "frame") pendingFrame = message;
  else if (message.type === "closed") { showFigures(message.stats, true); closed("the run is over"); }
};
socket.onclose = () => closed(view.closed ? null : "the connection to the server was lost");

document.getElementById("stop").onclick = () => {
  if (socket.readyState !== WebSocket.OPEN) return;
  socket.send(JSON.stringify({stop: true}));
  view.stopSent = true;
  const button = document.getElementById("stop");
  button.disabled = true;
  button.textContent = "Stop asked";
};

function setUp(layout) {
  view.layout = layout;
  document.getElementById("title").textContent = layout.title;
  document.title = layout.title + ": live view";
  if (!layout.stop) document.getElementById("stop").style.display = "none";
  if (layout.frames) document.getElementById("frame-caption").textContent = "camera: " + layout.frames;
  view.data = layout.sent.map(() => []);
  const box = document.getElementById("plots");
  const width = Math.max(400, box.clientWidth - 10);
  for (const plot of layout.plots) {
    const series = [{label: "t [s]"}];
    plot.traces.forEach((trace, i) => series.push({
      label: trace.label, stroke: COLOURS[i % COLOURS.length], width: 1.5,
      dash: trace.dash ? [6, 4] : undefined, spanGaps: trace.constant !== undefined,
    }));
    const options = {
      title: plot.title + " [" + plot.unit + "]", width: width, height: 200, series: series,
      scales: {x: {time: false}}, axes: [{label: "time [s]"}, {label: plot.unit}],
      legend: {live: false},
    };
    const element = document.createElement("div");
    box.appendChild(element);
    view.plots.push({plot: plot, chart: new uPlot(options, [[]].concat(plot.traces.map(() => [])), element)});
  }
  requestAnimationFrame(draw);
}

function addRecords(message) {
  if (!view.data) return;
  message.columns.forEach((column, i) => { for (const v of column) view.data[i].push(v); });
  const t = view.data[0];
  if (t.length) {
    view.lastTime = t[t.length - 1];
    let drop = 0;
    while (drop < t.length && t[drop] < view.lastTime - view.layout.window_s) drop++;
    if (drop) view.data.forEach((column) => column.splice(0, drop));
  }
  showFigures(message.stats);
  dirty = true;
}

let fpsSince = performance.now(), fpsCount = 0;
function draw(now) {
  if (dirty && view.data) {
    dirty = false;
    const began = performance.now();
    const sent = view.layout.sent, t = view.data[0];
    for (const {plot, chart} of view.plots) {
      const columns = plot.traces.map((trace) => trace.column !== undefined
        ? view.data[sent.indexOf(trace.column)].map((v) => (v === null ? null : v * trace.scale))
        : t.map((_, i) => (i === 0 || i === t.length - 1 ? trace.constant : null)));  // one segment
      chart.batch(() => {
        chart.setData([t].concat(columns), false);
        chart.setScale("x", {min: view.lastTime - view.layout.window_s, max: view.lastTime});
      });
    }
    view.drawn++;
    view.drawMs += performance.now() - began;
    fpsCount++;
  }
  if (figuresPending && performance.now() - figuresShown >= 250) showFigures(figuresPending, true);
  if (now - fpsSince >= 1000) {
    view.fps = fpsCount * 1000 / (now - fpsSince);
    fpsSince = now; fpsCount = 0;
    document.getElementById("fps").textContent = view.fps.toFixed(0);
  }
  if (!view.closed) requestAnimationFrame(draw);
}

function number(value, unit) { return value === null || value === undefined ? "-" : value + (unit || ""); }

// the figures' text at most 4 times a second (each change of the page's text is a layout and a
// repaint; the numbers cannot be read faster), the last one always
let figuresShown = -Infinity, figuresPending = null;
function showFigures(stats, now) {
  if (!stats) return;
  figuresPending = stats;
  const at = performance.now();
  if (!now && at - figuresShown < 250) return;
  figuresShown = at;
  figuresPending = null;
  document.getElementById("cycles").textContent = stats.cycles;
  document.getElementById("late").textContent = stats.late === undefined ? "-" : stats.late
    + (stats.cycles ? " (" + (100 * stats.late / stats.cycles).toFixed(2) + " %)" : "");
  document.getElementById("period_p99").textContent = number(stats.period_p99_ms, " ms");
  document.getElementById("latency_p50").textContent = number(stats.latency_p50_ms, " ms");
  document.getElementById("latency_p99").textContent = number(stats.latency_p99_ms, " ms");
}

function showState(state) {
  view.state = state;
  const label = document.getElementById("state");
  label.textContent = state.state;
  label.className = "state " + state.state;
  document.getElementById("reason").textContent = state.reason ? "stopped: " + state.reason : "";
  document.getElementById("messages").textContent = state.messages.join("\n");
  if (state.state === "stopped") document.getElementById("stop").disabled = true;
}

function closed(why) {
  if (view.closed && why === null) return;
  view.closed = true;
  document.getElementById("stop").disabled = true;
  if (why) {
    const label = document.getElementById("state");
    label.textContent = (view.state ? view.state.state + "; " : "") + why;
    label.className = "state closed";
  }
}

async function showFrame(meta, buffer) {
  if (!meta) return;
  const blob = new Blob([buffer], {type: "image/png"});
  const image = await createImageBitmap(blob);
  const canvas = document.getElementById("frame");
  if (canvas.width !== image.width || canvas.height !== image.height) {
    canvas.width = image.width; canvas.height = image.height;
  }
  const g = canvas.getContext("2d");
  g.drawImage(image, 0, 0);
  const s = 1 / meta.step;
  const axes = view.layout && view.layout.axes;
  if (axes) {  // the calibration's axes in the sphere's plane
    for (const [name, colour] of [["x", "#ff5050"], ["y", "#50ff50"]]) {
      g.strokeStyle = colour; g.fillStyle = colour; g.lineWidth = 2;
      g.beginPath(); g.moveTo(axes.origin[0] * s, axes.origin[1] * s); g.lineTo(axes[name][0] * s, axes[name][1] * s);
      g.stroke();
      g.font = "14px sans-serif"; g.fillText(name, axes[name][0] * s + 4, axes[name][1] * s + 4);
    }
  }
  if (meta.window[0] !== null) {  // where the detector searched
    const [u0, u1, v0, v1] = meta.window;
    g.strokeStyle = "#ffd000"; g.lineWidth = 1;
    g.strokeRect(u0 * s, v0 * s, (u1 - u0) * s, (v1 - v0) * s);
  }
  if (meta.found) {
    g.strokeStyle = "#00c8ff"; g.lineWidth = 2;
    g.beginPath(); g.arc(meta.u * s, meta.v * s, 16 * s, 0, 2 * Math.PI); g.stroke();
  }
  view.frameBlob = blob;  // the PNG as received
  view.frameMeta = meta;
  view.frames++;
  document.getElementById("frame-caption").textContent = "camera at t = " + meta.t.toFixed(2) + " s: "
    + (meta.found ? "sphere at (" + meta.u.toFixed(1) + ", " + meta.v.toFixed(1) + ") px" : "no sphere found")
    + (axes ? "; axes: " + (axes.length_m * 100) + " cm in the sphere's plane" : "");
}
