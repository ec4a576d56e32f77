// Status page: watches the robot over /ws (observer) and polls /api/status; the stop button
// sends a protocol "stop", which needs the control token (from #token=... or asked for once).
"use strict";

const PROTOCOL_VERSION = 2;
const $ = (id) => document.getElementById(id);
let socket = null;
let stopCount = 0;
let pendingStop = null;

function tokenFromFragment() {
  const match = /(?:^|[#&])token=([^&]+)/.exec(window.location.hash);
  return match ? decodeURIComponent(match[1]) : null;
}

let token = tokenFromFragment();

function wsUrl() {
  const scheme = window.location.protocol === "https:" ? "wss" : "ws";
  return `${scheme}://${window.location.host}/ws`;
}

let refusal = null;

function connect(onWelcome) {
  socket = new WebSocket(wsUrl());
  socket.onopen = () => {
    const hello = { type: "hello", version: PROTOCOL_VERSION, observe: true, client: "status-page" };
    if (token) hello.token = token;
    socket.send(JSON.stringify(hello));
  };
  socket.onmessage = (event) => {
    const message = JSON.parse(event.data);
    handle(message);
    if (message.type === "welcome" && onWelcome) {
      const then = onWelcome;
      onWelcome = null;
      then();
    }
  };
  socket.onclose = () => {
    if (!refusal) {
      $("link").textContent = "disconnected, retrying…";
      $("link").className = "bad";
    }
    setTimeout(() => connect(), 1000);
  };
}

function handle(message) {
  switch (message.type) {
    case "welcome":
      refusal = null;
      $("link").textContent = `connected (${message.role})`;
      $("link").className = "ok";
      $("session").textContent = message.session_id;
      break;
    case "hello_refused":
      refusal = message;
      $("link").textContent = `refused: ${message.message}`;
      $("link").className = "bad";
      if (message.code === "bad_token") token = null;
      break;
    case "lease":
      $("lease").textContent = message.controlled ? "an operator holds control" : "nobody";
      break;
    case "ack":
      if (message.id === pendingStop) {
        $("stop-result").textContent = message.accepted
          ? `Stopped: ${message.message}` : `Stop refused (${message.code}): ${message.message}`;
        $("stop-result").className = message.accepted ? "ok" : "bad";
        if (message.code === "no_lease") token = null;
        pendingStop = null;
      }
      break;
    case "telemetry":
      showTelemetry(message);
      break;
    default:
      break;
  }
}

function showTelemetry(t) {
  $("margin").textContent = t.stability_margin_m === null ? "– (fewer than 3 grips)"
    : `${(t.stability_margin_m * 1000).toFixed(1)} mm`;
  $("power").textContent = t.power_total_w === null ? "–" : `${t.power_total_w.toFixed(1)} W`;
  $("primitive").textContent = t.primitive
    ? `${t.primitive.name} ${t.primitive.limb || ""} ${(t.primitive.progress * 100).toFixed(0)} %`
    : "idle";
  $("event").textContent = t.last_event || "–";
  const faults = $("faults");
  faults.replaceChildren();
  for (const fault of t.faults) {
    const item = document.createElement("li");
    item.className = "bad";
    item.textContent = fault.message;
    faults.appendChild(item);
  }
  if (!t.faults.length) faults.innerHTML = "<li>none</li>";
  const limbs = $("limbs");
  limbs.querySelectorAll("tr.limb").forEach((row) => row.remove());
  for (const limb of t.limbs) {
    const row = document.createElement("tr");
    row.className = "limb";
    for (const text of [limb.limb, limb.contact ? "yes" : "no", limb.grip]) {
      const cell = document.createElement("td");
      cell.textContent = text;
      row.appendChild(cell);
    }
    limbs.appendChild(row);
  }
}

async function pollStatus() {
  try {
    const response = await fetch("/api/status");
    const status = await response.json();
    $("robot").textContent = status.robot_running ? `running (${status.mode})` : "not running";
    $("robot").className = status.robot_running ? "ok" : "bad";
    $("recording").textContent = status.recording || "off";
  } catch (error) {
    $("robot").textContent = "server unreachable";
    $("robot").className = "bad";
  }
}

function sendStop() {
  if (!token) {
    const entered = window.prompt("Control token (printed when the server started):");
    if (!entered) return;
    token = entered.trim();
    // reconnect so that the hello carries the token; the stop goes out once welcomed
    const old = socket;
    old.onclose = null;
    old.close();
    connect(sendStop);
    return;
  }
  if (!socket || socket.readyState !== WebSocket.OPEN) {
    $("stop-result").textContent = "not connected to the server";
    $("stop-result").className = "bad";
    return;
  }
  stopCount += 1;
  pendingStop = `page-stop-${stopCount}`;
  socket.send(JSON.stringify({ type: "stop", id: pendingStop }));
  $("stop-result").textContent = "stop sent…";
}

$("stop").addEventListener("click", sendStop);
fetch("/api/settings").then((r) => r.json()).then((settings) => {
  $("console-link").href = settings.console_url;
  $("console-link").title = `start it with: limbero console --robot ${wsUrl()}`;
}).catch(() => {});
connect();
pollStatus();
setInterval(pollStatus, 1000);
