// navrun's page: the camera view with the network's scores and the command drawn over it, the
// supervisor's state, and, driven by hand, a joystick and the dead man's switch. The switch is held
// only while a finger, the mouse button or Space is down on it; the page says so to navrun every
// SEND_MS, and says it let go at once. navrun stops the robot when it hears nothing.
"use strict";

const SEND_MS = 20;
const view = document.getElementById("view");
const ctx = view.getContext("2d");
const note = document.getElementById("note");
const hand = { steer: 0, throttle: 0, strafe: 0, held: false };
let socket = null;
let hello = null;
let status = null;
let framesDrawn = 0;
let rates = [];

function connect() {
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  socket = new WebSocket(`${scheme}://${location.host}/ws${location.search}`);
  socket.binaryType = "blob";
  socket.onopen = () => setPill("link", "page linked", true);
  socket.onclose = () => {
    setPill("link", "page lost: reconnecting", false);
    letGo();
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => (typeof event.data === "string" ? onText(JSON.parse(event.data)) : onFrame(event.data));
}

function onText(message) {
  if (message.type === "hello") {
    hello = message;
    document.getElementById("profile").textContent = `navrun ${message.profile}`;
    document.getElementById("hand").hidden = message.mode !== "teleop";
    document.getElementById("record").hidden = !message.recording_possible;
  } else if (message.type === "status") {
    status = message;
    rates.push([performance.now(), message.tick]);
    rates = rates.slice(-20);
    showStatus();
  } else if (message.type === "refused") {
    note.textContent = message.why;
  }
}

async function onFrame(blob) {
  const bitmap = await createImageBitmap(blob);
  if (view.width !== bitmap.width || view.height !== bitmap.height) {
    view.width = bitmap.width;
    view.height = bitmap.height;
  }
  ctx.drawImage(bitmap, 0, 0);
  bitmap.close();
  drawOverlay();
  framesDrawn += 1;
  document.body.dataset.frames = String(framesDrawn);
}

function drawOverlay() {
  if (!status || !hello) return;
  const w = view.width, h = view.height;
  const scores = status.scores || [];
  const barW = w / Math.max(1, scores.length);
  scores.forEach((score, i) => {
    ctx.fillStyle = i === status.model_class ? "rgba(46, 204, 113, 0.85)" : "rgba(255, 255, 255, 0.55)";
    ctx.fillRect(i * barW + 1, h - score * h * 0.25, barW - 2, score * h * 0.25);
  });
  if (status.steer_deg !== null) {
    const hardest = Math.max(...hello.classes_deg.map(Math.abs), 1);
    const angle = (-status.steer_deg / hardest) * (Math.PI / 3);
    const length = h * 0.3 * Math.min(1, 0.3 + status.speed_mps);
    ctx.strokeStyle = status.speed_mps > 0 ? "#f1c40f" : "#888";
    ctx.lineWidth = Math.max(2, w / 80);
    ctx.beginPath();
    ctx.moveTo(w / 2, h);
    ctx.lineTo(w / 2 + length * Math.sin(angle), h - length * Math.cos(angle));
    ctx.stroke();
  }
}

function showStatus() {
  const good = status.state === "ARMED";
  setPill("state", status.state + (status.holder ? ` · ${status.holder === hello.you ? "you drive" : status.holder + " drives"}` : ""), good);
  const [t0, k0] = rates[0], [t1, k1] = rates[rates.length - 1];
  const fps = t1 > t0 ? ((k1 - k0) * 1000) / (t1 - t0) : 0;
  document.getElementById("rates").textContent =
    `${fps.toFixed(0)} Hz · misses ${status.deadline_misses} · stops ${status.safe_stops} · link ${status.link_healthy ? "ok" : "LOST"}` +
    (status.measured_speed_mps === null ? "" : ` · ${status.measured_speed_mps.toFixed(2)} m/s`);
  document.body.dataset.measuredSpeed = String(status.measured_speed_mps);
  document.getElementById("record").classList.toggle("on", status.recording === true);
  document.getElementById("record").textContent = status.recording ? "stop recording" : "record";
}

function setPill(id, text, good) {
  const pill = document.getElementById(id);
  pill.textContent = text;
  pill.classList.toggle("good", good === true);
  pill.classList.toggle("bad", good === false);
}

function send(message) {
  if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
}

function sendHand() {
  send({ type: "hand", ...hand });
}

function hold(held) {
  if (hand.held === held) return;
  hand.held = held;
  document.getElementById("deadman").classList.toggle("held", held);
  sendHand();
}

function letGo() {
  hold(false);
}

setInterval(() => hand.held && sendHand(), SEND_MS);

const deadman = document.getElementById("deadman");
deadman.addEventListener("pointerdown", (e) => { deadman.setPointerCapture(e.pointerId); hold(true); });
for (const type of ["pointerup", "pointercancel", "lostpointercapture"]) deadman.addEventListener(type, letGo);
window.addEventListener("keydown", (e) => { if (e.code === "Space") { e.preventDefault(); hold(true); } });
window.addEventListener("keyup", (e) => { if (e.code === "Space") letGo(); });
window.addEventListener("blur", letGo);
document.addEventListener("visibilitychange", () => document.hidden && letGo());

const stick = document.getElementById("stick");
const knob = document.getElementById("knob");
function moveStick(e) {
  const box = stick.getBoundingClientRect();
  const radius = box.width / 2;
  let x = (e.clientX - box.left - radius) / radius;
  let y = (e.clientY - box.top - radius) / radius;
  const r = Math.hypot(x, y);
  if (r > 1) { x /= r; y /= r; }
  hand.steer = -x;                // pushed right turns right: negative, as navrun's steering
  hand.throttle = Math.max(0, -y);  // up drives forwards
  knob.style.left = `${50 + x * 50}%`;
  knob.style.top = `${50 + y * 50}%`;
}
function centreStick() {
  hand.steer = 0;
  hand.throttle = 0;
  knob.style.left = knob.style.top = "50%";
  if (hand.held) sendHand();
}
stick.addEventListener("pointerdown", (e) => { stick.setPointerCapture(e.pointerId); moveStick(e); });
stick.addEventListener("pointermove", (e) => { if (stick.hasPointerCapture(e.pointerId)) moveStick(e); });
for (const type of ["pointerup", "pointercancel"]) stick.addEventListener(type, centreStick);

document.getElementById("stop").addEventListener("click", () => { letGo(); send({ type: "stop" }); });
document.getElementById("arm").addEventListener("click", () => send({ type: "arm" }));
document.getElementById("record").addEventListener("click", () => send({ type: "record", on: !(status && status.recording) }));

connect();
