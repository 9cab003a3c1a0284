// The text control of string params, and of `file` params (an image source): a name, an
// embedded image (a data: URI) or, with a workspace, an image uploaded into its assets/.

import { el } from "./dom.js";

let assetUpload = null; // (file) -> the service's AssetSaved, when there is a workspace

/** With a workspace, `file` params also get an "upload" button: the image goes into the
 * workspace's assets/ and the param names it (`upload(file)` -> {name}). */
export function setAssetUpload(upload) {
  assetUpload = upload;
}

/** A text field; a `file` param also gets an "embed" button (the file as a data: URI) and,
 * with a workspace, an "upload" one (the file into assets/, named by the param). */
export function stringControl(p, value, set) {
  const isFile = p.kind === "file";
  const isData = isFile && typeof value === "string" && value.startsWith("data:");
  const box = el("input", { type: "text", value: isData ? "" : (value ?? ""),
                            placeholder: isData ? `embedded image (${Math.round(value.length
                              * 0.75 / 1024)} KB)` : isFile ? "texture name" : "" });
  box.addEventListener("change", () => set(box.value));
  if (!isFile) return [box];
  const file = el("input", { type: "file", accept: "image/png,image/jpeg", hidden: "" });
  file.addEventListener("change", () => {
    const f = file.files[0];
    if (!f) return;
    const reader = new FileReader();
    reader.onload = () => set(String(reader.result));
    reader.readAsDataURL(f);
  });
  const embed = el("label", { class: "button small", title: "embed an image file" }, "embed", file);
  if (!assetUpload) return [box, embed];
  const up = el("input", { type: "file", accept: "image/png,image/jpeg", hidden: "" });
  up.addEventListener("change", async () => {
    const f = up.files[0];
    up.value = "";
    if (!f) return;
    box.placeholder = `uploading ${f.name}…`;
    try {
      set((await assetUpload(f)).name);
    } catch (err) {
      box.placeholder = `${f.name} refused: ${err.message}`;
      box.classList.add("invalid");
    }
  });
  const upload = el("label", { class: "button small", title: "upload an image into the " +
                               "workspace's assets/ and name it here" }, "upload", up);
  return [box, embed, upload];
}
