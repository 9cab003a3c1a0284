// The preview scene built from the scene controls (see texgraph/renderer/scene.py).

import { postJSON } from "./api.js";
import { geometryOf, meshes, wireMeshes } from "./meshes.js";

export const sceneState = {
  model: "blinn-phong",
  geometry: "sphere", // a shape name, or a mesh's id ("sha256:...", "bundled:...")
  azimuth: -35,   // degrees, 0 = light in front of the object (+z)
  elevation: 35,  // degrees above the horizon
  intensity: 1.0,
  exposure: 0.0,  // EV stops
};

/** Unit vector towards the light for azimuth / elevation in degrees (y up, +z front). */
export function towardsLight(azimuth, elevation) {
  const a = (azimuth * Math.PI) / 180;
  const e = (elevation * Math.PI) / 180;
  return [Math.cos(e) * Math.sin(a), Math.sin(e), Math.cos(e) * Math.cos(a)];
}

export function sceneJSON(s = sceneState) {
  const l = towardsLight(s.azimuth, s.elevation);
  const round = (x) => Math.round(x * 1e6) / 1e6;
  return {
    geometry: geometryOf(s.geometry),
    model: s.model,
    exposure: s.exposure,
    lights: [
      { type: "ambient", intensity: 0.05 },
      // a directional light's `direction` is the way the light travels: -L
      { type: "directional", direction: l.map((c) => round(-c)), intensity: s.intensity },
    ],
  };
}

/** POST /api/render; an uploaded mesh the service forgot is uploaded again (meshes.js). */
export function postRender(body) {
  return meshes.retrying((b) => postJSON("/api/render", b), body);
}

/** Wire the shading, geometry, size and light controls; `changed()` after each edit,
 * `notify(text, kind)` for a refused mesh upload. */
export function wireScene(changed, notify) {
  const $ = (sel) => document.querySelector(sel);
  const label = () => {
    const s = sceneState;
    $("#light-out").textContent = `az ${s.azimuth}°, el ${s.elevation}°, I ${s.intensity.toFixed(2)}, ` +
      `${s.exposure >= 0 ? "+" : ""}${s.exposure.toFixed(1)} EV`;
  };
  for (const radio of document.querySelectorAll('input[name="model"]')) {
    radio.addEventListener("change", () => { sceneState.model = radio.value; changed(); });
  }
  wireMeshes({
    select: $("#geometry"), file: $("#mesh-file"), status: $("#mesh-status"), notify,
    choose: (value) => { sceneState.geometry = value; changed(); },
  });
  $("#size").addEventListener("change", () => changed());
  for (const key of ["azimuth", "elevation", "intensity", "exposure"]) {
    $(`#${key}`).addEventListener("input", (e) => {
      sceneState[key] = parseFloat(e.target.value);
      label();
      changed();
    });
  }
  label();
}
