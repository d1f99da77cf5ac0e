// The setup page of diminishd (docs/web.md): every action is one request of the control
// protocol's command table, POSTed to /api/command; the state comes from /api/status and the
// events stream; the preview is an MJPEG stream of the chosen view.
'use strict';

const $ = (id) => document.getElementById(id);
let status = null;
let selected = -1;      // index of the selected ROI
let events = null;
let refreshTimer = null;

async function api(path, options = {}) {
  const response = await fetch(path, Object.assign({ credentials: 'same-origin' }, options));
  if (response.status === 401) { showLogin(); throw new Error('log in first'); }
  return response;
}

// One command of the control protocol; resolves to its data, rejects with its error.
async function command(request) {
  const response = await api('/api/command', {
    method: 'POST', headers: { 'Content-Type': 'application/json' }, body: JSON.stringify(request),
  });
  const reply = await response.json();
  if (!reply.ok) throw new Error(reply.error);
  return reply.data;
}

function say(text, error = false) {
  const m = $('message');
  m.textContent = text;
  m.className = error ? 'message error' : 'message';
}

// Runs a command from a button, saying what came of it.
async function act(label, request, after) {
  try {
    const data = await command(request);
    say(label + ': done');
    if (after) after(data);
  } catch (e) {
    say(label + ': ' + e.message, true);
  }
  scheduleRefresh();
}

function showLogin() {
  $('login').hidden = false;
  $('app').hidden = true;
}

async function start() {
  const session = await fetch('/api/session', { credentials: 'same-origin' });
  if (session.status === 401) return showLogin();
  $('login').hidden = true;
  $('app').hidden = false;
  setView($('view').value);
  connectEvents();
  await refresh();
  loadModels();
  loadSettings();
  loadLog();
  setInterval(loadLog, 3000);
  setInterval(refresh, 2000);
}

function setView(view) {
  $('preview').src = '/api/preview.mjpeg?view=' + encodeURIComponent(view) + '&t=' + Date.now();
}

function connectEvents() {
  if (events) events.close();
  events = new EventSource('/api/events');
  events.onmessage = (message) => {
    let e;
    try { e = JSON.parse(message.data); } catch (_) { return; }
    if (e.type === 'capture.progress') showCaptureProgress(e);
    else if (e.type === 'calibration.progress') showCalibrationProgress(e);
    else if (e.type === 'model') loadModels();
    scheduleRefresh();
  };
}

function scheduleRefresh() {
  if (refreshTimer) return;
  refreshTimer = setTimeout(() => { refreshTimer = null; refresh(); }, 150);
}

async function refresh() {
  try {
    const reply = await (await api('/api/status')).json();
    if (!reply.ok) throw new Error(reply.error);
    status = reply.data;
    showStatus();
  } catch (e) {
    $('state').textContent = 'no answer';
    $('state').className = 'badge warn';
  }
}

function showStatus() {
  const s = status;
  $('state').textContent = s.state + (s.model ? ' · ' + (s.model.name || 'unsaved model') : '');
  $('state').className = 'badge';
  $('tracking').textContent = s.diminish ? s.diminish.pipeline_state : '';
  $('tracking').hidden = !s.diminish;
  $('degraded').hidden = s.degraded.length === 0;
  $('degraded').textContent = s.degraded.join(', ');
  $('degraded').title = Object.entries(s.reasons || {}).map(([k, v]) => k + ': ' + v).join('\n');
  const src = s.source || {};
  const lat = src.latency || {};
  $('rate').textContent = (src.frame_rate || 0).toFixed(1) + ' fps · p50 ' + (lat.p50_ms || 0).toFixed(1) +
    ' ms · p99 ' + (lat.p99_ms || 0).toFixed(1) + ' ms';
  if (s.capture) showCaptureProgress(s.capture);
  else if (s.state !== 'capturing' && s.state !== 'building') $('capture-progress').textContent = '';
  if (s.calibration) showCalibrationProgress(s.calibration);
  showRois(s.rois || []);
}

function showCaptureProgress(p) {
  const parts = [p.phase, (p.keyframes || 0) + ' keyframes', (p.vertices || 0) + ' vertices'];
  if (p.coverage !== undefined) parts.push('coverage ' + Math.round(100 * p.coverage) + '%');
  if (p.view_range_deg !== undefined) parts.push('views over ' + p.view_range_deg.toFixed(1) + '°');
  if (p.message) parts.push(p.message);
  $('capture-progress').textContent = parts.join(' · ');
}

function showCalibrationProgress(p) {
  $('calibration-progress').textContent = p.accepted + ' views kept of ' + p.found + ' found · coverage ' +
    Math.round(100 * p.coverage) + '%' + (p.enough ? ' · enough: stop to calibrate' : '') + (p.hint ? ' · ' + p.hint : '');
}

// What an ROI is, for the list: a cylinder's radius and height (model units), a region's corners.
function roiShape(roi) {
  return roi.outline ? ['region', roi.outline.length + ' corners']
                     : ['cylinder', 'r ' + roi.radius.toPrecision(3) + ', h ' + roi.height.toPrecision(3)];
}

function showRois(rois) {
  const body = $('rois').querySelector('tbody');
  body.textContent = '';
  if (selected >= rois.length) selected = rois.length - 1;
  rois.forEach((roi, i) => {
    const row = document.createElement('tr');
    if (i === selected) row.className = 'selected';
    const pick = document.createElement('td');
    const radio = document.createElement('input');
    radio.type = 'radio';
    radio.name = 'roi';
    radio.checked = i === selected;
    radio.onchange = () => { selected = i; showRois(rois); };
    pick.appendChild(radio);
    row.appendChild(pick);
    for (const text of ['#' + i, ...roiShape(roi)]) {
      const cell = document.createElement('td');
      cell.textContent = text;
      row.appendChild(cell);
    }
    const del = document.createElement('td');
    const button = document.createElement('button');
    button.textContent = 'Delete';
    button.onclick = () => {
      const rest = rois.filter((_, j) => j !== i);
      if (selected === i) selected = -1;
      act('delete ROI', rest.length ? { cmd: 'roi.set', rois: rest } : { cmd: 'roi.clear' });
    };
    del.appendChild(button);
    row.appendChild(del);
    body.appendChild(row);
  });
  // Only a cylinder has a radius and height to edit; a region is drawn again instead.
  $('roi-edit').hidden = selected < 0 || !!rois[selected].outline;
  if (!$('roi-edit').hidden && document.activeElement !== $('roi-radius') && document.activeElement !== $('roi-height')) {
    $('roi-radius').value = rois[selected].radius.toPrecision(4);
    $('roi-height').value = rois[selected].height.toPrecision(4);
  }
}

// Pixel of the output under a mouse event (the preview may be drawn scaled).
function pixelOf(event) {
  const img = $('preview');
  const box = img.getBoundingClientRect();
  const x = (event.clientX - box.left) * (img.naturalWidth || box.width) / box.width;
  const y = (event.clientY - box.top) * (img.naturalHeight || box.height) / box.height;
  return { x, y, left: event.clientX - box.left, top: event.clientY - box.top };
}

// Drawing on the preview. Cylinder: a click where the object stands places it; a drag moves the
// selected cylinder. Ellipse: drag a box around the object. Polygon: click its corners, then
// double-click or "Finish polygon".
const shapeHints = {
  cylinder: 'Click where the object stands on its surface; drag to move the selected cylinder.',
  ellipse: 'Drag a box around the object: the ellipse inside it is the ROI.',
  polygon: 'Click the corners around the object, then double-click or press "Finish polygon".',
};
let pressed = null;
let corners = [];  // the polygon being drawn, pixels of the output

function shape() { return $('shape').value; }

function setShape() {
  $('shape-hint').textContent = shapeHints[shape()];
  $('cylinder-size').hidden = shape() !== 'cylinder';
  $('polygon-tools').hidden = shape() !== 'polygon';
  $('marker').hidden = true;
  corners = [];
  drawSketch(null);
}

// The outline being drawn, in the stage's pixels (the preview may be scaled).
function drawSketch(ellipseBox) {
  const img = $('preview');
  const box = img.getBoundingClientRect();
  const sx = box.width / (img.naturalWidth || box.width), sy = box.height / (img.naturalHeight || box.height);
  const e = $('sketch-ellipse'), p = $('sketch-polygon');
  e.setAttribute('rx', 0);
  e.setAttribute('ry', 0);
  p.setAttribute('points', '');
  if (ellipseBox) {
    e.setAttribute('cx', ellipseBox.cx * sx);
    e.setAttribute('cy', ellipseBox.cy * sy);
    e.setAttribute('rx', ellipseBox.rx * sx);
    e.setAttribute('ry', ellipseBox.ry * sy);
  }
  p.setAttribute('points', corners.map((c) => c.x * sx + ',' + c.y * sy).join(' '));
  $('sketch').hidden = !ellipseBox && corners.length === 0;
}

function ellipseBetween(a, b) {
  return { cx: (a.x + b.x) / 2, cy: (a.y + b.y) / 2, rx: Math.abs(b.x - a.x) / 2, ry: Math.abs(b.y - a.y) / 2 };
}

function onPress(event) {
  event.preventDefault();
  pressed = pixelOf(event);
}

function onMove(event) {
  if (!pressed || shape() !== 'ellipse') return;
  drawSketch(ellipseBetween(pressed, pixelOf(event)));
}

async function placeRegion(request) {
  const rois = (status && status.rois) || [];
  const append = $('append').checked;
  request.append = append;
  await act('place ROI', request, () => { selected = append ? rois.length : 0; });
}

async function finishPolygon() {
  if (corners.length < 3) return say('a polygon needs at least 3 corners', true);
  const polygon = corners.map((c) => [c.x, c.y]);
  corners = [];
  drawSketch(null);
  await placeRegion({ cmd: 'roi.region', polygon });
}

async function onRelease(event) {
  if (!pressed) return;
  const from = pressed;
  pressed = null;
  const to = pixelOf(event);
  if (shape() === 'ellipse') {
    const e = ellipseBetween(from, to);
    drawSketch(null);
    if (e.rx < 3 || e.ry < 3) return say('drag a box around the object to draw an ellipse', true);
    return placeRegion({ cmd: 'roi.region', ellipse: { centre: [e.cx, e.cy], radii: [e.rx, e.ry] } });
  }
  if (shape() === 'polygon') {
    const last = corners[corners.length - 1];
    if (!last || Math.hypot(to.x - last.x, to.y - last.y) > 2) corners.push({ x: to.x, y: to.y });
    return drawSketch(null);
  }
  const marker = $('marker');
  marker.style.left = to.left + 'px';
  marker.style.top = to.top + 'px';
  marker.hidden = false;
  const radius = Number($('radius-px').value) || 40, height = Number($('height-px').value) || 80;
  const rois = (status && status.rois) || [];
  const dragged = Math.hypot(to.x - from.x, to.y - from.y) > 8;
  if (dragged && selected >= 0 && selected < rois.length && !rois[selected].outline) {
    // Move: place a new ROI where the drag ended, then put it in the selected one's place.
    try {
      await command({ cmd: 'roi.place', x: to.x, y: to.y, radius_px: radius, height_px: height, append: true });
      const now = (await (await api('/api/status')).json()).data.rois;
      const moved = now[now.length - 1];
      const list = rois.map((r, i) => (i === selected ? Object.assign({}, moved, { radius: r.radius, height: r.height }) : r));
      await command({ cmd: 'roi.set', rois: list });
      say('ROI #' + selected + ' moved');
    } catch (e) {
      say('move ROI: ' + e.message, true);
    }
    scheduleRefresh();
    return;
  }
  const append = $('append').checked;
  await act('place ROI', { cmd: 'roi.place', x: to.x, y: to.y, radius_px: radius, height_px: height, append }, () => {
    selected = append ? rois.length : 0;
  });
}

async function loadModels() {
  let list;
  try {
    list = (await (await api('/api/models')).json()).data.models;
  } catch (e) { return; }
  const box = $('models');
  box.textContent = '';
  if (!list.length) box.textContent = 'No saved models.';
  for (const m of list) {
    const row = document.createElement('div');
    row.className = 'model' + (m.active ? ' active' : '');
    const img = document.createElement('img');
    img.alt = m.name;
    img.src = '/api/models/' + encodeURIComponent(m.name) + '/thumbnail.jpg';
    row.appendChild(img);
    const name = document.createElement('span');
    name.textContent = m.name + ' (' + Math.round(m.bytes / 1024) + ' KiB)';
    row.appendChild(name);
    for (const [label, cmd] of [['Info', 'model.info'], ['Load', 'model.load'], ['Delete', 'model.delete']]) {
      const b = document.createElement('button');
      b.textContent = label;
      b.onclick = () => {
        if (cmd === 'model.delete' && !confirm('Delete model ' + m.name + '?')) return;
        act(label.toLowerCase() + ' ' + m.name, { cmd, name: m.name }, (data) => {
          if (cmd === 'model.info') {
            $('model-info').hidden = false;
            $('model-info').textContent = JSON.stringify(data, null, 2);
          } else loadModels();
        });
      };
      row.appendChild(b);
    }
    box.appendChild(row);
  }
}

async function loadSettings() {
  try {
    $('settings').textContent = (await (await api('/api/config')).json()).data.text;
  } catch (e) { /* shown as empty */ }
}

async function loadLog() {
  try {
    const log = $('log');
    const atEnd = log.scrollTop + log.clientHeight >= log.scrollHeight - 4;
    log.textContent = (await (await api('/api/log')).json()).data.lines.join('\n');
    if (atEnd) log.scrollTop = log.scrollHeight;
  } catch (e) { /* next time */ }
}

function wire() {
  $('login-form').onsubmit = async (event) => {
    event.preventDefault();
    const response = await fetch('/api/login', {
      method: 'POST', headers: { 'Content-Type': 'application/json' }, credentials: 'same-origin',
      body: JSON.stringify({ token: $('token').value }),
    });
    if (response.ok) start();
    else $('login-error').textContent = (await response.json()).error;
  };
  $('view').onchange = () => setView($('view').value);
  $('stage').addEventListener('mousedown', onPress);
  window.addEventListener('mousemove', onMove);
  window.addEventListener('mouseup', onRelease);
  $('stage').addEventListener('dblclick', (event) => { event.preventDefault(); if (shape() === 'polygon') finishPolygon(); });
  $('shape').onchange = setShape;
  $('polygon-done').onclick = finishPolygon;
  $('polygon-undo').onclick = () => { corners.pop(); drawSketch(null); };
  setShape();
  $('capture-start').onclick = () => act('capture start', { cmd: 'capture.start' });
  $('capture-stop').onclick = () => act('capture stop', { cmd: 'capture.stop' });
  $('capture-cancel').onclick = () => act('capture cancel', { cmd: 'capture.cancel' });
  $('save').onclick = () => act('save', { cmd: 'model.save', name: $('save-name').value }, loadModels);
  $('diminish-on').onclick = () => act('diminish on', { cmd: 'diminish.on' });
  $('diminish-off').onclick = () => act('diminish off', { cmd: 'diminish.off' });
  $('snapshot').onclick = () => act('snapshot', { cmd: 'snapshot' }, (data) => {
    const links = $('snapshot-links');
    links.textContent = 'frame ' + data.source_index + (data.diminished ? ', diminished: ' : ': ');
    links.dataset.snapshot = JSON.stringify(data);
    for (const part of ['input', 'output']) {
      const a = document.createElement('a');
      a.href = '/api/snapshots/' + encodeURIComponent(data.name + '-' + part + '.png');
      a.textContent = data.name + '-' + part + '.png';
      a.download = a.textContent;
      links.appendChild(a);
      links.appendChild(document.createTextNode(' '));
    }
  });
  $('roi-apply').onclick = () => {
    const roi = status && status.rois && status.rois[selected];
    if (!roi) return;
    act('resize ROI', {
      cmd: 'roi.adjust', index: selected,
      radius_delta: Number($('roi-radius').value) - roi.radius, height_delta: Number($('roi-height').value) - roi.height,
    });
  };
  $('calibrate-start').onclick = () => {
    const request = { cmd: 'calibrate', action: 'start' };
    if ($('pattern').value) request.pattern = $('pattern').value;
    act('calibrate start', request);
  };
  $('calibrate-stop').onclick = () => act('calibrate', { cmd: 'calibrate', action: 'stop' },
    (d) => say('calibrated: rms ' + d.rms_px.toFixed(2) + ' px (' + d.verdict + ')'));
  $('calibrate-cancel').onclick = () => act('calibrate cancel', { cmd: 'calibrate', action: 'cancel' });
}

wire();
start();
