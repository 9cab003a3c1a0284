// The preview scene built from the scene controls (see texgraph/renderer/scene.py).

export const sceneState = {
  model: "blinn-phong",
  geometry: "sphere",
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
    geometry: s.geometry,
    model: s.model,
    exposure: s.exposure,
    lights: [
      { type: "ambient", intensity: 0.05 },
      // a directional light's `direction` is the way the light travels: -L
      { type: "directional", direction: l.map((c) => round(-c)), intensity: s.intensity },
    ],
  };
}

/** Wire the shading, geometry, size and light controls; `changed()` after each edit. */
export function wireScene(changed) {
  const $ = (sel) => document.querySelector(sel);
  const label = () => {
    const s = sceneState;
    $("#light-out").textContent = `az ${s.azimuth}°, el ${s.elevation}°, I ${s.intensity.toFixed(2)}, ` +
      `${s.exposure >= 0 ? "+" : ""}${s.exposure.toFixed(1)} EV`;
  };
  for (const radio of document.querySelectorAll('input[name="model"]')) {
    radio.addEventListener("change", () => { sceneState.model = radio.value; changed(); });
  }
  $("#geometry").addEventListener("change", (e) => { sceneState.geometry = e.target.value; changed(); });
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
