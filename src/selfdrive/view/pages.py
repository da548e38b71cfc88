"""The HTML of the live view and the calibration page (no external files, no frameworks)."""

from __future__ import annotations

import json

_STYLE = """
body { font-family: system-ui, sans-serif; background: #1d1f21; color: #e8e8e8; margin: 16px; }
h1 { font-size: 20px; margin: 0 0 12px 0; }
.row { display: flex; flex-wrap: wrap; gap: 12px; align-items: flex-start; }
figure { margin: 0; } figcaption { font-size: 13px; color: #aaa; }
img { background: #000; max-width: 100%; min-width: 320px; min-height: 240px; }
table { border-collapse: collapse; font-size: 15px; }
td { padding: 3px 10px 3px 0; vertical-align: top; } td.k { color: #aaa; }
button { font-size: 18px; padding: 8px 22px; margin: 10px 10px 0 0; border: 0; border-radius: 6px; cursor: pointer; }
#stop { background: #d33; color: #fff; } #resume, #save { background: #3a7; color: #fff; }
.held { color: #f66; font-weight: bold; } #msg { color: #fc6; }
input[type=range] { width: 260px; }
"""


def _page(title: str, body: str, script: str, token: str | None) -> bytes:
    return f"""<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>{_STYLE}</style></head>
<body>{body}
<script>
const TOKEN = {json.dumps(token or "")};
const Q = TOKEN ? "?token=" + encodeURIComponent(TOKEN) : "";
function withToken(path) {{ return path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(TOKEN); }}
function url(path) {{ return TOKEN ? withToken(path) : path; }}
async function api(method, path, body) {{
  const opts = {{method: method, cache: "no-store", headers: {{"X-Selfdrive-Token": TOKEN}}}};
  if (body !== undefined) {{ opts.body = JSON.stringify(body); opts.headers["Content-Type"] = "application/json"; }}
  const r = await fetch(path, opts);
  if (!r.ok) throw new Error(path + ": " + r.status + " " + (await r.text()));
  return r.json();
}}
{script}
</script></body></html>
""".encode()


def live_page(token: str | None, poll_ms: int = 250) -> bytes:
    body = """
<h1>selfdrive live view</h1>
<div class="row">
  <figure><img id="stream" alt="annotated camera stream"><figcaption>camera, annotated</figcaption></figure>
  <figure><img id="mask" alt="binary lane mask"><figcaption>lane mask and strips</figcaption></figure>
  <div>
    <table>
      <tr><td class="k">mode</td><td id="mode">-</td></tr>
      <tr><td class="k">command</td><td id="cmd">-</td></tr>
      <tr><td class="k">detections</td><td id="dets">-</td></tr>
      <tr><td class="k">fps</td><td id="fps">-</td></tr>
      <tr><td class="k">latency</td><td id="latency">-</td></tr>
      <tr><td class="k">frame</td><td id="frame">-</td></tr>
      <tr><td class="k">reason</td><td id="reason">-</td></tr>
    </table>
    <button id="stop">Stop</button><button id="resume">Resume</button>
    <div id="msg"></div>
  </div>
</div>"""
    script = f"""
document.getElementById("stream").src = url("/stream.mjpg");
document.getElementById("mask").src = url("/mask.mjpg");
function show(id, text) {{ document.getElementById(id).textContent = text; }}
async function poll() {{
  try {{
    const s = await api("GET", "/api/status");
    show("mode", s.mode === null ? "-" : s.mode);
    document.getElementById("mode").className = s.held ? "held" : "";
    const c = s.cmd;
    show("cmd", "vx " + c.vx.toFixed(3) + " m/s, vy " + c.vy.toFixed(3) + " m/s, wz " + c.wz.toFixed(3) + " rad/s");
    const dets = s.detections.map(d => d.class_name + " " + d.score.toFixed(2));
    show("dets", dets.length ? dets.join(", ") : "none");
    show("fps", s.fps.toFixed(1));
    show("latency", s.latency_ms.toFixed(2) + " ms");
    show("frame", s.frame === null ? "-" : s.frame + " at " + s.t_s.toFixed(2) + " s");
    show("reason", s.reason || "-");
    show("msg", s.controls ? (s.stop_requested ? "stopping..." : "") : "this run has no stop hook");
  }} catch (e) {{ show("msg", "no contact: " + e.message); }}
  setTimeout(poll, {int(poll_ms)});
}}
document.getElementById("stop").onclick = () => api("POST", "/api/stop").catch(e => show("msg", e.message));
document.getElementById("resume").onclick = () => api("POST", "/api/resume").catch(e => show("msg", e.message));
poll();
"""
    return _page("selfdrive live view", body, script, token)


def calibration_page(token: str | None, lab_min: tuple[int, int, int], lab_max: tuple[int, int, int],
                     frames: int, target: str) -> bytes:
    rows = []
    for i, ch in enumerate("Lab"):
        for kind, vals in (("min", lab_min), ("max", lab_max)):
            rows.append(
                f'<tr><td class="k">{ch} {kind}</td><td><input type="range" min="0" max="255" '
                f'id="{ch}{kind}" value="{int(vals[i])}"></td><td id="{ch}{kind}v">{int(vals[i])}</td></tr>'
            )
    body = f"""
<h1>selfdrive colour calibration</h1>
<div class="row">
  <figure><img id="preview" alt="mask preview">
    <figcaption>line pixels in magenta, strips in yellow</figcaption></figure>
  <div>
    <table>{"".join(rows)}
      <tr><td class="k">frame</td><td><input type="range" min="0" max="{max(0, frames - 1)}" id="frame" value="0"></td>
          <td id="framev">0</td></tr>
    </table>
    <table><tr><td class="k">quality</td><td id="quality">-</td></tr></table>
    <button id="save">Save to {target}</button>
    <div id="msg"></div>
  </div>
</div>"""
    script = """
const ids = ["Lmin", "Lmax", "amin", "amax", "bmin", "bmax"];
function limits() {
  const v = ids.map(id => parseInt(document.getElementById(id).value, 10));
  return {lab_min: [v[0], v[2], v[4]], lab_max: [v[1], v[3], v[5]]};
}
function show(id, text) { document.getElementById(id).textContent = text; }
let timer = null;
function refresh() {
  for (const id of ids.concat(["frame"])) show(id + "v", document.getElementById(id).value);
  const t = limits();
  const bad = [0, 1, 2].some(i => t.lab_min[i] > t.lab_max[i]);
  if (bad) { show("msg", "a minimum is above its maximum"); return; }
  show("msg", "");
  const qs = "lmin=" + t.lab_min.join(",") + "&lmax=" + t.lab_max.join(",");
  const frame = document.getElementById("frame").value;
  document.getElementById("preview").src = url("/preview.jpg?" + qs + "&frame=" + frame);
  clearTimeout(timer);
  timer = setTimeout(async () => {
    try {
      const q = await api("GET", "/api/quality?" + qs);
      show("quality", "score " + q.score.toFixed(2) + ", line " + (100 * q.line_frac).toFixed(1)
        + " % of strip pixels, Fisher " + q.fisher.toFixed(1) + ", found in "
        + (100 * q.strips_found_frac).toFixed(0) + " % of strips");
    } catch (e) { show("quality", e.message); }
  }, 150);
}
for (const id of ids.concat(["frame"])) document.getElementById(id).oninput = refresh;
document.getElementById("save").onclick = async () => {
  try { const r = await api("POST", "/api/save", limits()); show("msg", "saved " + r.saved); }
  catch (e) { show("msg", e.message); }
};
refresh();
"""
    return _page("selfdrive calibration", body, script, token)
