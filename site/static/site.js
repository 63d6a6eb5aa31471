// crystalbox site: the index filters and the visual pages' difference map. Plain JS, no network.
"use strict";

function cbFilter() {
  const get = (id) => { const e = document.getElementById(id); return e ? e.value : ""; };
  const section = get("f-section"), effect = get("f-effect"), status = get("f-status");
  let shown = 0, total = 0;
  document.querySelectorAll("tr.test").forEach((tr) => {
    total += 1;
    const statuses = (tr.dataset.statuses || "").split("|");
    const ok = (!section || tr.dataset.section === section) && (!effect || tr.dataset.effect === effect) &&
      (!status || statuses.indexOf(status) >= 0);
    tr.style.display = ok ? "" : "none";
    if (ok) shown += 1;
  });
  const count = document.getElementById("shown");
  if (count) count.textContent = shown + " of " + total + " tests shown";
}

function cbPixels(img, w, h) {
  const c = document.createElement("canvas");
  c.width = w; c.height = h;
  const g = c.getContext("2d", {willReadFrequently: true});
  g.drawImage(img, 0, 0, w, h);
  return g.getImageData(0, 0, w, h);
}

function cbShowDiff(userImg) {
  const ref = document.getElementById("ref");
  const w = ref.naturalWidth, h = ref.naturalHeight;
  const a = cbPixels(ref, w, h), b = cbPixels(userImg, w, h);
  const yours = document.getElementById("yours"), diff = document.getElementById("diff");
  [yours, diff].forEach((c) => { c.width = w; c.height = h; });
  yours.getContext("2d", {willReadFrequently: true}).putImageData(b, 0, 0);
  const gain = Number(document.getElementById("gain").value) || 1;
  const d = diff.getContext("2d", {willReadFrequently: true}).createImageData(w, h);
  let sum = 0, max = 0, differing = 0;
  for (let i = 0; i < a.data.length; i += 4) {
    let m = 0;
    for (let k = 0; k < 3; k++) {
      const e = Math.abs(a.data[i + k] - b.data[i + k]);
      d.data[i + k] = Math.min(255, e * gain);
      sum += e; if (e > m) m = e;
    }
    d.data[i + 3] = 255;
    if (m > 0) differing += 1;
    if (m > max) max = m;
  }
  diff.getContext("2d", {willReadFrequently: true}).putImageData(d, 0, 0);
  const n = w * h;
  const sized = (userImg.naturalWidth === w && userImg.naturalHeight === h) ? "" :
    " (your image, " + userImg.naturalWidth + "x" + userImg.naturalHeight + ", was scaled to " + w + "x" + h + ")";
  document.getElementById("diff-stats").textContent = "mean |difference| " + (sum / (3 * n)).toFixed(3) +
    " of 255, largest " + max + ", " + (100 * differing / n).toFixed(2) + " % of pixels differ" + sized;
  document.body.dataset.diffDone = String(Number(document.body.dataset.diffDone || 0) + 1);
}

function cbLoadFile(file) {
  if (!file) return;
  const stats = document.getElementById("diff-stats");
  if (file.type && file.type !== "image/png") {
    stats.textContent = "expected a PNG image, got " + file.type;
    return;
  }
  const reader = new FileReader();
  reader.onload = () => {
    const img = new Image();
    img.onload = () => cbShowDiff(img);
    img.onerror = () => { stats.textContent = "this file is not a PNG image the browser can read"; };
    img.src = reader.result;
  };
  reader.readAsDataURL(file);
}

document.addEventListener("DOMContentLoaded", () => {
  document.querySelectorAll(".filters select").forEach((s) => s.addEventListener("change", cbFilter));
  if (document.getElementById("f-section")) cbFilter();
  const drop = document.getElementById("drop");
  if (!drop) return;
  const input = document.getElementById("file");
  input.addEventListener("change", () => cbLoadFile(input.files[0]));
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => {
    e.preventDefault(); drop.classList.remove("over");
    cbLoadFile(e.dataTransfer.files[0]);
  });
});
