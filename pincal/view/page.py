"""The view's web page: meshcat's viewer under a legend, a caption of the current pose, labels and stepping.

:func:`page_html` is the page ``/pincal/`` that :class:`pincal.view.server.MeshcatServer`
serves; :func:`view_routes` adds the two requests its script makes to the server's controller
(a :class:`pincal.view.visualization.CalibrationView`):

- ``GET /pincal/state``: the current pose (number, caption, labelled points), polled twice a
  second so that stepping from the terminal shows in the page too;
- ``POST /pincal/pose?index=K``: show pose ``K`` (0-based); the slider, the buttons, the arrow
  keys and "play" send it.

The page places the camera (position and target, computed from the robot's and the points'
extent) and labels the current pose's points by projecting them on the screen every frame.
Colours of the error tips (:func:`error_colours`) follow matplotlib's viridis on a log scale.
"""

from __future__ import annotations

import asyncio
import html
import json
from typing import Any, Protocol

import numpy as np
from numpy.typing import ArrayLike

from pincal.kinematics.lie import Array

#: Colour map of the error tips (matplotlib's name) and the number of stops of its CSS gradient.
COLOUR_MAP = "viridis"
_GRADIENT_STOPS = 8


class PoseController(Protocol):
    """What the page's requests call (implemented by :class:`pincal.view.visualization.CalibrationView`)."""

    def state(self) -> dict[str, Any]:
        """The current pose: ``pose``, ``n_poses``, ``caption``, ``summary``, ``labels``."""
        ...

    def select(self, index: int) -> dict[str, Any]:
        """Show pose ``index`` (0-based) and return the new state."""
        ...


def error_colours(errors_m: ArrayLike, low_m: float, high_m: float) -> Array:
    """``(N, 3)`` RGB in [0, 1] of errors on a logarithmic scale from ``low_m`` (dark) to ``high_m`` (bright)."""
    import matplotlib

    errors = np.maximum(np.asarray(errors_m, dtype=float), 1e-300)
    t = (np.log(errors) - np.log(low_m)) / (np.log(high_m) - np.log(low_m))
    return np.asarray(matplotlib.colormaps[COLOUR_MAP](np.clip(t, 0.0, 1.0)))[:, :3]


def gradient_css() -> str:
    """The colour scale of :func:`error_colours` as a CSS ``linear-gradient`` (dark to bright)."""
    import matplotlib

    stops = matplotlib.colormaps[COLOUR_MAP](np.linspace(0.0, 1.0, _GRADIENT_STOPS))
    colours = ", ".join("#" + "".join(f"{round(255 * c):02x}" for c in rgba[:3]) for rgba in stops)
    return f"linear-gradient(to right, {colours})"


def view_routes(server: Any) -> list[tuple[str, Any]]:
    """Tornado routes of the page's requests, answered by ``server.controller`` (404 while it is None)."""
    import tornado.web

    def controller() -> PoseController:
        if server.controller is None:
            raise tornado.web.HTTPError(404)
        return server.controller

    class StateHandler(tornado.web.RequestHandler):
        def get(self) -> None:
            self.set_header("Cache-Control", "no-store")
            self.write(controller().state())

    class PoseHandler(tornado.web.RequestHandler):
        async def post(self) -> None:
            try:
                index = int(self.get_argument("index"))
            except ValueError as exc:
                raise tornado.web.HTTPError(400, "index must be an integer") from exc
            # The view sends its drawing to this same server: run it off the server's event loop.
            state = await asyncio.get_running_loop().run_in_executor(None, controller().select, index)
            self.set_header("Cache-Control", "no-store")
            self.write(state)

    return [(r"/pincal/state", StateHandler), (r"/pincal/pose", PoseHandler)]


def page_html(title: str, legend_html: str, options: dict[str, Any] | None = None) -> str:
    """The page: meshcat's viewer, the legend, the caption and the stepping controls.

    Args:
        title: the page title.
        legend_html: the legend's HTML (already escaped).
        options: ``{"camera": {"position": [x, y, z], "target": [x, y, z]}, "n_poses": N}`` in
            three.js coordinates; no camera set-up or stepping without them.
    """
    options = options or {}
    n_poses = int(options.get("n_poses", 0))
    controls = (
        ""
        if n_poses == 0
        else f"""<div id="pincal-steps">
<button id="pincal-prev" title="previous pose (left arrow)">&#9664;</button>
<input id="pincal-slider" type="range" min="1" max="{n_poses}" value="1">
<button id="pincal-next" title="next pose (right arrow)">&#9654;</button>
<button id="pincal-play" title="step through the poses, one a second">play</button>
</div>"""
    )
    return f"""<!DOCTYPE html>
<html>
<head>
<meta charset="utf-8">
<title>{html.escape(title)}</title>
<style>
body {{ margin: 0; }}
#meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}
#pincal-legend {{ position: absolute; top: 8px; left: 8px; max-width: 27em; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.85); border-radius: 4px; font: 12px sans-serif; pointer-events: none; }}
#pincal-legend .swatch, #pincal-legend .dot {{ display: inline-block; width: 11px; height: 11px; margin-right: 5px; }}
#pincal-legend .dot {{ border-radius: 50%; }}
#pincal-legend .simulated {{ color: #b00; font-weight: bold; }}
#pincal-legend .scale span {{ vertical-align: middle; }}
#pincal-legend .bar {{ display: inline-block; width: 9em; height: 9px; margin: 0 5px; }}
#pincal-caption {{ position: absolute; bottom: 8px; left: 8px; right: 8px; padding: 6px 10px;
  background: rgba(255, 255, 255, 0.88); border-radius: 4px; font: 14px sans-serif; }}
#pincal-caption .summary {{ font-size: 12px; color: #444; }}
#pincal-steps {{ margin-top: 4px; }}
#pincal-slider {{ width: 50%; vertical-align: middle; }}
.pincal-label {{ position: absolute; font: bold 12px sans-serif; padding: 1px 4px; border-radius: 3px;
  background: rgba(255, 255, 255, 0.8); pointer-events: none; white-space: nowrap; }}
</style>
</head>
<body>
<div id="meshcat-pane"></div>
<div id="pincal-legend">{legend_html}</div>
<div id="pincal-caption"><div id="pincal-pose"></div><div class="summary" id="pincal-summary"></div>{controls}</div>
<div id="pincal-labels"></div>
<script src="/static/main.min.js"></script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
viewer.connect();
var pincal = {json.dumps(options)};
if (pincal.camera) {{
  viewer.camera.position.set.apply(viewer.camera.position, pincal.camera.position);
  viewer.controls.target.set.apply(viewer.controls.target, pincal.camera.target);
  viewer.controls.update();
  viewer.set_dirty();
}}
var pincalState = null, pincalPlaying = null, pincalDragging = false;
function pincalShow(state) {{
  pincalState = state;
  document.getElementById("pincal-pose").textContent = state.caption;
  document.getElementById("pincal-summary").textContent = state.summary;
  var slider = document.getElementById("pincal-slider");
  if (slider && !pincalDragging) slider.value = state.pose + 1;
  var box = document.getElementById("pincal-labels");
  box.innerHTML = "";
  state.labels.forEach(function (label) {{
    var div = document.createElement("div");
    div.className = "pincal-label";
    div.style.color = label.colour;
    div.textContent = label.text;
    box.appendChild(div);
  }});
}}
function pincalRequest(method, url) {{
  return fetch(url, {{method: method, cache: "no-store"}}).then(function (r) {{ return r.ok ? r.json() : null; }})
    .then(function (state) {{ if (state) pincalShow(state); }}).catch(function () {{}});
}}
function pincalGo(index) {{ return pincalRequest("POST", "/pincal/pose?index=" + index); }}
function pincalStep(delta) {{ if (pincalState) pincalGo(pincalState.pose + delta); }}
function pincalOnTop() {{
  // the current pose's points and vectors are drawn over the robots (the measured point is often inside the tool)
  var node = viewer.scene_tree.find(["meshcat", "pincal", "pose"]);
  node.object.traverse(function (o) {{
    if (o.material && o.material.depthTest) {{ o.material.depthTest = false; o.renderOrder = 10; viewer.set_dirty(); }}
  }});
}}
function pincalPlaceLabels() {{
  pincalOnTop();
  if (pincalState) {{
    var divs = document.getElementById("pincal-labels").children;
    var w = window.innerWidth, h = window.innerHeight;
    pincalState.labels.forEach(function (label, k) {{
      var v = viewer.camera.position.clone().set(label.at[0], label.at[1], label.at[2]).project(viewer.camera);
      var div = divs[k];
      if (!div) return;
      div.style.display = v.z < 1 ? "block" : "none";
      // the measured point's label on its left, the predictions' on their right, one above the other
      var x = (v.x + 1) / 2 * w, y = (1 - v.y) / 2 * h;
      div.style.left = (k === 0 ? x - 14 - div.offsetWidth : x + 14) + "px";
      div.style.top = (y - 9 + (k === 0 ? 0 : 11 * (2 * k - 3))) + "px";
    }});
  }}
  requestAnimationFrame(pincalPlaceLabels);
}}
if (pincal.n_poses) {{
  document.getElementById("pincal-prev").onclick = function () {{ pincalStep(-1); }};
  document.getElementById("pincal-next").onclick = function () {{ pincalStep(1); }};
  var slider = document.getElementById("pincal-slider");
  slider.oninput = function () {{ pincalDragging = true; }};
  slider.onchange = function () {{ pincalDragging = false; pincalGo(slider.value - 1); }};
  document.getElementById("pincal-play").onclick = function () {{
    var button = document.getElementById("pincal-play");
    if (pincalPlaying) {{ clearInterval(pincalPlaying); pincalPlaying = null; button.textContent = "play"; }}
    else {{ pincalPlaying = setInterval(function () {{ pincalStep(1); }}, 1000); button.textContent = "pause"; }}
  }};
  document.addEventListener("keydown", function (e) {{
    if (e.key === "ArrowRight") pincalStep(1);
    if (e.key === "ArrowLeft") pincalStep(-1);
  }});
  setInterval(function () {{ pincalRequest("GET", "/pincal/state"); }}, 500);
  pincalRequest("GET", "/pincal/state");
  requestAnimationFrame(pincalPlaceLabels);
}}
</script>
</body>
</html>
"""
