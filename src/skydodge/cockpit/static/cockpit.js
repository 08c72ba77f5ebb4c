// The cockpit page: the pilot's keys and gamepad become the action a = (a0, a1) in [-1, 1]^2
// of the envs (psi_ref = psi_mission + a0 * 90 deg, phi_ref = (a1 + 1) / 2 * phi_max), sent to
// the server, which flies it and streams the camera back (protocol.py has the messages).
"use strict";

const HEADING_STEP = 0.05; // a0 per key press: 4.5 deg of heading reference
const BANK_STEP = 0.1; // a1 per key press: 1.75 deg of bank limit
const DEADZONE = 0.1; // of a gamepad's stick

const $ = (id) => document.getElementById(id);
const view = $("view");
const context = view.getContext("2d");

// What the page knows; exposed for the browser tests and the benchmark.
const cockpit = {
  socket: null,
  session: sessionStorage.getItem("skydodge-session"),
  flying: false,
  paused: false,
  attaching: false,
  command: { heading: 0, bank: 0.6 }, // the server's too, until the pilot moves it
  seq: 0,
  pressedAt: new Map(), // command number -> when its key went down (ms)
  latencies: [], // ms from a key press to the first frame drawn with its command
  frameTimes: [], // ms at which each frame was drawn
  last: null, // the last frame's header
  ended: null, // the last flight's outcome
  errors: [],
  header: null, // the JSON header waiting for its binary
};
window.cockpit = cockpit;

function send(message) {
  if (cockpit.socket && cockpit.socket.readyState === WebSocket.OPEN) {
    cockpit.socket.send(JSON.stringify(message));
  }
}
cockpit.send = send;

function clamp(value) {
  return Math.max(-1, Math.min(1, Math.round(value * 100) / 100));
}

function setCommand(heading, bank) {
  heading = clamp(heading);
  bank = clamp(bank);
  if (heading === cockpit.command.heading && bank === cockpit.command.bank) return;
  cockpit.command = { heading, bank };
  cockpit.seq += 1;
  cockpit.pressedAt.set(cockpit.seq, performance.now());
  send({ type: "command", heading, bank, seq: cockpit.seq });
}

// ------------------------------------------------------------------ connection
function connect() {
  const socket = new WebSocket(`ws://${location.host}/ws`);
  socket.binaryType = "blob";
  cockpit.socket = socket;
  socket.onopen = () => {
    $("connection").textContent = "connected";
    $("connection").className = "status live";
    if (cockpit.flying && cockpit.session) {
      cockpit.attaching = true; // take the paused flight back, keeping the session it was in
      send({ type: "attach", session: cockpit.session });
    }
  };
  socket.onclose = () => {
    $("connection").textContent = "disconnected: reconnecting…";
    $("connection").className = "status";
    setTimeout(connect, 1000);
  };
  socket.onmessage = (event) => {
    if (typeof event.data === "string") received(JSON.parse(event.data));
    else binary(event.data);
  };
}

function received(message) {
  switch (message.type) {
    case "frame":
    case "ended":
      cockpit.header = message;
      break;
    case "state":
      if (message.session && (!cockpit.attaching || message.attached)) {
        cockpit.session = message.session;
        sessionStorage.setItem("skydodge-session", message.session);
        cockpit.attaching = false;
      }
      if (message.encounter !== undefined) startedFlight(message);
      cockpit.paused = message.paused;
      $("pause").textContent = cockpit.paused ? "resume" : "pause";
      break;
    case "error":
      if (cockpit.attaching) cockpit.attaching = cockpit.flying = false;
      cockpit.errors.push(message.message);
      $("message").textContent = message.message;
      break;
  }
}

async function binary(blob) {
  const header = cockpit.header;
  cockpit.header = null;
  if (header === null) return;
  if (header.type === "ended") return endedFlight(header, blob);
  const image = await createImageBitmap(blob);
  if (view.height !== image.height) view.height = image.height;
  context.drawImage(image, 0, 0);
  const now = performance.now();
  cockpit.frameTimes.push(now);
  for (const [seq, pressed] of cockpit.pressedAt) {
    if (seq <= header.seq && header.flying === "pilot") {
      cockpit.latencies.push(now - pressed);
      cockpit.pressedAt.delete(seq);
    }
  }
  cockpit.last = header;
  showHud(header);
}

function showHud(h) {
  $("hud-time").textContent = h.time_s.toFixed(1);
  $("hud-heading").textContent = h.heading_deg.toFixed(1);
  $("hud-bank").textContent = h.bank_deg.toFixed(1);
  $("hud-psi").textContent = (h.psi_ref_deg >= 0 ? "+" : "") + h.psi_ref_deg.toFixed(1);
  $("hud-phi").textContent = h.phi_ref_deg.toFixed(1);
  $("hud-airspeed").textContent = h.airspeed_ms.toFixed(1);
  $("hud-range").textContent = h.range_m.toFixed(0);
  $("hud-flying").textContent = h.flying + (h.engaged ? " (avoiding)" : "");
}

function startedFlight(state) {
  cockpit.flying = true;
  cockpit.pressedAt.clear();
  cockpit.ended = null;
  $("message").textContent = "";
  $("after").hidden = true;
  for (const id of ["pause", "restart"]) $(id).disabled = false;
  $("takeover").disabled = state.pilot === "human" || state.pilot === "replay";
  view.focus();
}

function endedFlight(outcome, blob) {
  cockpit.flying = false;
  cockpit.ended = outcome;
  $("pause").disabled = true;
  $("takeover").disabled = true;
  const volume = outcome.nmac_volume;
  const verdict = outcome.nmac ? "NMAC" : "clear";
  $("outcome").textContent =
    `${verdict}: closest ${outcome.min_horizontal_m.toFixed(0)} m horizontally and ` +
    `${outcome.min_vertical_m.toFixed(0)} m vertically (${outcome.min_separation_m.toFixed(0)} m ` +
    `apart); a ${outcome.intruder}'s NMAC is closer than ${volume.horizontal_m.toFixed(0)} m ` +
    `and ${volume.vertical_m.toFixed(0)} m. Flown straight on: ` +
    `${outcome.unequipped_min_separation_m.toFixed(0)} m` +
    `${outcome.unequipped_nmac ? ", an NMAC" : ""}. ${outcome.duration_s.toFixed(1)} s` +
    (outcome.saved ? `; recorded as ${outcome.saved}.` : ".");
  $("map").src = URL.createObjectURL(blob);
  $("after").hidden = false;
  listFlights();
}

// ------------------------------------------------------------------ the pilot's hands
const KEYS = {
  ArrowLeft: [-HEADING_STEP, 0], a: [-HEADING_STEP, 0],
  ArrowRight: [HEADING_STEP, 0], d: [HEADING_STEP, 0],
  ArrowUp: [0, BANK_STEP], w: [0, BANK_STEP],
  ArrowDown: [0, -BANK_STEP], s: [0, -BANK_STEP],
};

document.addEventListener("keydown", (event) => {
  if (["INPUT", "SELECT", "TEXTAREA"].includes(document.activeElement.tagName)) return;
  const key = event.key.length === 1 ? event.key.toLowerCase() : event.key;
  const { heading, bank } = cockpit.command;
  if (key in KEYS) {
    setCommand(heading + KEYS[key][0], bank + KEYS[key][1]);
  } else if (key === "c") {
    setCommand(0, bank);
  } else if (key === "p" || key === " ") {
    togglePause();
  } else if (key === "t") {
    takeOver();
  } else {
    return;
  }
  event.preventDefault();
});

let stickActive = false;
const padWas = {};
function pollGamepad() {
  for (const pad of navigator.getGamepads ? navigator.getGamepads() : []) {
    if (!pad) continue;
    const x = pad.axes[0] || 0;
    const { heading, bank } = cockpit.command;
    if (Math.abs(x) > DEADZONE) {
      setCommand(x, bank);
      stickActive = true;
    } else if (stickActive) {
      setCommand(0, bank); // the stick springs back: so does the heading reference
      stickActive = false;
    }
    const edge = (index) => {
      const down = Boolean(pad.buttons[index] && pad.buttons[index].pressed);
      const pressed = down && !padWas[index];
      padWas[index] = down;
      return pressed;
    };
    if (edge(12)) setCommand(cockpit.command.heading, bank + BANK_STEP);
    if (edge(13)) setCommand(cockpit.command.heading, bank - BANK_STEP);
    if (edge(9)) togglePause();
    if (edge(0)) takeOver();
  }
  requestAnimationFrame(pollGamepad);
}

function togglePause() {
  if (cockpit.flying) send({ type: cockpit.paused ? "resume" : "pause" });
}

function takeOver() {
  if (!$("takeover").disabled) {
    send({ type: "takeover" });
    $("takeover").disabled = true;
  }
}

// ------------------------------------------------------------------ the forms
async function loadOptions() {
  const options = await (await fetch("/api/options")).json();
  const fill = (select, values) => {
    for (const value of values) select.add(new Option(value, value));
  };
  fill($("suite"), options.suites);
  fill($("intruder"), options.intruders);
  fill($("pilot"), options.pilots);
  fill($("policy"), options.policies);
}

function flyMessage() {
  const source = document.querySelector("input[name=source]:checked").value;
  const encounter = source === "suite"
    ? { suite: $("suite").value, index: Number($("index").value) }
    : { intruder: $("intruder").value, seed: Number($("seed").value) };
  const message = {
    type: "fly", encounter, pilot: $("pilot").value, name: $("name").value,
    speed: Number($("speed").value),
  };
  if ($("policy").value) message.policy = $("policy").value;
  return message;
}

$("choose").addEventListener("submit", (event) => {
  event.preventDefault();
  cockpit.command = { heading: 0, bank: 0.6 };
  send(flyMessage());
});
$("pause").addEventListener("click", togglePause);
$("takeover").addEventListener("click", takeOver);
$("restart").addEventListener("click", () => {
  cockpit.command = { heading: 0, bank: 0.6 };
  send({ type: "restart" });
});
$("speed").addEventListener("change", () => {
  if (cockpit.flying) send({ type: "speed", value: Number($("speed").value) });
  view.focus();
});

async function listFlights() {
  const flights = await (await fetch("/api/flights")).json();
  const body = $("flights");
  body.replaceChildren();
  for (const flight of flights) {
    const row = body.insertRow();
    const separation = flight.min_separation_m === null ? "–" : `${flight.min_separation_m.toFixed(0)} m`;
    for (const text of [flight.name, flight.pilot, flight.kind, flight.encounter, flight.intruder,
      flight.steps, flight.outcome, separation]) {
      row.insertCell().textContent = text;
    }
    const actions = row.insertCell();
    const replay = document.createElement("button");
    replay.textContent = "replay";
    replay.onclick = () => send({ type: "replay", name: flight.name, speed: Number($("speed").value) });
    const remove = document.createElement("button");
    remove.textContent = "delete";
    remove.onclick = async () => {
      await fetch(`/api/flights/${encodeURIComponent(flight.name)}`, { method: "DELETE" });
      listFlights();
    };
    actions.append(replay, remove);
  }
}

loadOptions();
listFlights();
connect();
requestAnimationFrame(pollGamepad);
