// The operator page: send a picture (or a boundary) to the service, show what it found.
// Plain JavaScript, no framework, no build step, nothing from another host. The parameter
// controls are built from the service's own OpenAPI document (the query parameters of the
// operation planGrasp), so a parameter added to the service appears here by itself. The
// service writes those parameters into the page (service/ui.py), so the controls are there
// as the page loads; only a page without them (saved to a file) reads /openapi.json.
"use strict";

(function () {
  const OPERATION = "planGrasp";
  // Shown first, in this order, when the service has them; every other one goes under
  // "More parameters".
  const MAIN = ["profile", "objects", "roi", "at", "calibration", "mm_per_px", "homography",
    "select", "min_quality", "margin", "min_contact_distance", "keep_out", "max_span",
    "min_region", "contact_regions"];

  const $ = (id) => document.getElementById(id);
  const form = $("form");
  const fileInput = $("image");
  const boundaryInput = $("boundary");
  const keyInput = $("api-key");
  const drop = $("drop");
  let droppedFile = null; // a file dropped on the box (a file input cannot be set from JS)
  let parameters = []; // [{name, kind, values, control}]
  let overlayUrl = null;

  // ------------------------------------------------------------------ parameters

  function resolve(schema, components) {
    // The parameter's schema with $ref followed and a nullable anyOf reduced to its type.
    let s = schema || {};
    for (let i = 0; i < 8 && s.$ref; i++) {
      s = components[s.$ref.split("/").pop()] || {};
    }
    const options = s.anyOf || s.oneOf;
    if (options) {
      const kept = options.map((o) => resolve(o, components)).filter((o) => o.type !== "null");
      if (kept.length === 1) return Object.assign({}, kept[0], { default: s.default });
      const enums = kept.filter((o) => o.enum).flatMap((o) => o.enum);
      if (enums.length && enums.length === kept.reduce((n, o) => n + (o.enum ? o.enum.length : 1), 0)) {
        return { type: "string", enum: enums, default: s.default };
      }
      return { type: "string", default: s.default };
    }
    return s;
  }

  function control(param, components) {
    const schema = resolve(param.schema, components);
    const id = "param-" + param.name;
    const box = document.createElement("div");
    box.className = "param";
    const label = document.createElement("label");
    label.htmlFor = id;
    label.textContent = param.name;
    box.appendChild(label);
    let input;
    let kind = schema.type || "string";
    if (schema.enum || kind === "boolean") {
      input = document.createElement("select");
      const values = schema.enum || [true, false];
      const empty = document.createElement("option");
      empty.value = "";
      empty.textContent = schema.default !== undefined && schema.default !== null
        ? "default (" + schema.default + ")" : "default";
      input.appendChild(empty);
      for (const v of values) {
        const opt = document.createElement("option");
        opt.value = String(v);
        opt.textContent = String(v);
        input.appendChild(opt);
      }
    } else {
      input = document.createElement("input");
      if (kind === "integer" || kind === "number") {
        input.type = "number";
        input.step = kind === "integer" ? "1" : "any";
      } else {
        input.type = "text";
        input.spellcheck = false;
      }
      if (schema.default !== undefined && schema.default !== null) {
        input.placeholder = "default " + schema.default;
      }
    }
    input.id = id;
    input.name = param.name;
    box.appendChild(input);
    const text = param.description || schema.description;
    if (text) {
      const hint = document.createElement("p");
      hint.className = "hint";
      hint.id = id + "-hint";
      hint.textContent = text.replace(/`/g, "");
      input.setAttribute("aria-describedby", hint.id);
      box.appendChild(hint);
    }
    input.addEventListener("input", updateCurl);
    input.addEventListener("change", updateCurl);
    if (param.name === "keep_out") input.addEventListener("input", () => drawZones());
    return { name: param.name, kind: kind, control: input, box: box };
  }

  function embeddedParameters() {
    // {parameters, schemas} written into the page by the service, or null.
    const slot = $("plan-parameters");
    try {
      const data = slot ? JSON.parse(slot.textContent) : null;
      return data && Array.isArray(data.parameters) ? data : null;
    } catch (err) {
      return null;
    }
  }

  async function fetchParameters() {
    const r = await fetch("openapi.json");
    if (!r.ok) throw new Error("HTTP " + r.status);
    const doc = await r.json();
    let op = null;
    for (const item of Object.values(doc.paths || {})) {
      for (const candidate of Object.values(item)) {
        if (candidate && candidate.operationId === OPERATION) op = candidate;
      }
    }
    if (!op) throw new Error("the service has no operation " + OPERATION);
    return { parameters: op.parameters || [], schemas: (doc.components || {}).schemas || {} };
  }

  function buildParameters(data) {
    const status = $("params-status");
    const components = data.schemas || {};
    const query = data.parameters.filter((p) => p.in === "query");
    const rank = (p) => { const i = MAIN.indexOf(p.name); return i < 0 ? MAIN.length : i; };
    query.sort((a, b) => rank(a) - rank(b));
    for (const p of query) {
      const made = control(p, components);
      (MAIN.includes(p.name) ? $("params-main") : $("params-more")).appendChild(made.box);
      parameters.push(made);
    }
    status.textContent = query.length + " parameters; empty ones take the service's defaults.";
  }

  async function loadParameters() {
    const embedded = embeddedParameters();
    if (embedded) {
      buildParameters(embedded);
    } else {
      $("params-status").textContent = "Loading the parameter controls from the service…";
      try {
        buildParameters(await fetchParameters());
      } catch (err) {
        $("params-status").textContent =
          "Could not read the parameters (" + err.message + "); the defaults apply.";
      }
    }
    updateCurl();
  }

  function queryString() {
    const q = new URLSearchParams();
    for (const p of parameters) {
      const v = p.control.value.trim();
      if (v !== "") q.append(p.name, v);
    }
    const s = q.toString();
    return s ? "?" + s : "";
  }

  // ------------------------------------------------------------------ input

  function source() {
    return form.querySelector("input[name=source]:checked").value;
  }

  function setSource(value) {
    form.querySelector("input[name=source][value=" + value + "]").checked = true;
    updateCurl();
  }

  function chosenFile() {
    return droppedFile || (fileInput.files && fileInput.files[0]) || null;
  }

  function boundaryBody() {
    // The textarea holds {"boundary": ...} or a bare list of points.
    const text = boundaryInput.value.trim();
    if (!text) throw new Error("paste a boundary first");
    let value;
    try {
      value = JSON.parse(text);
    } catch (err) {
      throw new Error("the boundary is not valid JSON: " + err.message);
    }
    return JSON.stringify(Array.isArray(value) ? { boundary: value } : value);
  }

  // ------------------------------------------------------------------ keep-out zones
  // The chosen picture on a canvas at its own size (scaled down by CSS): a rectangle
  // dragged on it is added to the keep_out parameter, in the picture's pixels (x = column,
  // y = row, origin at the centre of the top-left pixel: docs/conventions.md).

  const canvas = $("zones-canvas");
  let picture = null; // the decoded picture (an Image), when the browser can show it
  let drag = null; // [x0, y0, x1, y1] while dragging (picture px)

  function zonesControl() {
    const p = parameters.find((q) => q.name === "keep_out");
    return p ? p.control : null;
  }

  function typedZones() {
    // The keep_out control's zones, when it holds a JSON list of zones (else none).
    const control = zonesControl();
    const text = control ? control.value.trim() : "";
    if (!text) return [];
    try {
      const value = JSON.parse(text);
      if (Array.isArray(value) && value.length && Array.isArray(value[0])
          && (Array.isArray(value[0][0]) || value[0].length === 4)) return value;
      if (Array.isArray(value) && value.length === 4 && !Array.isArray(value[0])) return [value];
    } catch (err) { /* not JSON: "x,y,w,h" */ }
    const parts = text.split(",").map(Number);
    return parts.length === 4 && parts.every(Number.isFinite) ? [parts] : [];
  }

  function drawZones() {
    if (!picture) return;
    const g = canvas.getContext("2d");
    g.drawImage(picture, 0, 0);
    g.lineWidth = Math.max(1, canvas.width / 400);
    const zones = typedZones().concat(drag ? [rectOf(drag)] : []);
    for (const z of zones) {
      g.beginPath();
      if (Array.isArray(z[0])) {
        z.forEach((v, i) => (i ? g.lineTo(v[0] + 0.5, v[1] + 0.5) : g.moveTo(v[0] + 0.5, v[1] + 0.5)));
        g.closePath();
      } else {
        g.rect(z[0] + 0.5, z[1] + 0.5, z[2], z[3]);
      }
      g.fillStyle = "rgba(200, 40, 40, 0.3)";
      g.strokeStyle = "rgb(200, 40, 40)";
      g.fill();
      g.stroke();
    }
  }

  function rectOf(d) {
    const x = Math.min(d[0], d[2]), y = Math.min(d[1], d[3]);
    return [x, y, Math.abs(d[2] - d[0]), Math.abs(d[3] - d[1])];
  }

  function pictureAt(e) {
    const box = canvas.getBoundingClientRect();
    const x = (e.clientX - box.left) * canvas.width / box.width - 0.5;
    const y = (e.clientY - box.top) * canvas.height / box.height - 0.5;
    return [Math.round(x * 10) / 10, Math.round(y * 10) / 10];
  }

  canvas.addEventListener("pointerdown", (e) => {
    const [x, y] = pictureAt(e);
    drag = [x, y, x, y];
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    [drag[2], drag[3]] = pictureAt(e);
    drawZones();
  });
  canvas.addEventListener("pointerup", (e) => {
    if (!drag) return;
    [drag[2], drag[3]] = pictureAt(e);
    const r = rectOf(drag);
    drag = null;
    const control = zonesControl();
    if (control && r[2] >= 1 && r[3] >= 1) {
      control.value = JSON.stringify(typedZones().concat([r]));
      updateCurl();
    }
    drawZones();
  });
  $("zones-clear").addEventListener("click", () => {
    const control = zonesControl();
    if (control) control.value = "";
    updateCurl();
    drawZones();
  });

  function showPicture(file) {
    picture = null;
    $("zones-box").hidden = true;
    if (!file) return;
    const img = new Image();
    const url = URL.createObjectURL(file);
    img.onload = () => {
      URL.revokeObjectURL(url);
      picture = img;
      canvas.width = img.naturalWidth;
      canvas.height = img.naturalHeight;
      $("zones-box").hidden = false;
      drawZones();
    };
    img.onerror = () => URL.revokeObjectURL(url); // a TIFF, say: zones are typed then
    img.src = url;
  }

  fileInput.addEventListener("change", () => {
    droppedFile = null;
    const f = chosenFile();
    $("image-name").textContent = f ? "Chosen: " + f.name : "";
    showPicture(f);
    setSource("image");
  });
  boundaryInput.addEventListener("input", () => setSource("boundary"));
  for (const r of form.querySelectorAll("input[name=source]")) r.addEventListener("change", updateCurl);
  keyInput.addEventListener("input", updateCurl);
  for (const name of ["dragenter", "dragover"]) {
    drop.addEventListener(name, (e) => { e.preventDefault(); drop.classList.add("over"); });
  }
  for (const name of ["dragleave", "drop"]) {
    drop.addEventListener(name, () => drop.classList.remove("over"));
  }
  drop.addEventListener("drop", (e) => {
    e.preventDefault();
    const f = e.dataTransfer && e.dataTransfer.files[0];
    if (!f) return;
    droppedFile = f;
    $("image-name").textContent = "Dropped: " + f.name;
    showPicture(f);
    setSource("image");
  });

  // ------------------------------------------------------------------ curl

  function shellQuote(s) {
    return "'" + s.replace(/'/g, "'\\''") + "'";
  }

  function updateCurl() {
    const url = new URL("v1/grasp" + queryString(), document.baseURI).href;
    const parts = ["curl -s"];
    if (keyInput.value) parts.push("-H \"Authorization: Bearer $DUALGRASP_API_KEY\"");
    if (source() === "image") {
      const f = chosenFile();
      parts.push("-F " + shellQuote("image=@" + (f ? f.name : "part.png")));
    } else {
      let body;
      try { body = boundaryBody(); } catch (err) { body = "{\"boundary\": []}"; }
      parts.push("-H 'Content-Type: application/json'", "-d " + shellQuote(body));
    }
    parts.push(shellQuote(url));
    $("curl").value = parts.join(" ");
  }

  $("copy").addEventListener("click", async () => {
    updateCurl();
    const text = $("curl").value;
    try {
      await navigator.clipboard.writeText(text);
      $("status").textContent = "The curl command is on the clipboard.";
    } catch (err) {
      // No clipboard outside a secure context (plain http to a cell's address): select it.
      $("curl").focus();
      $("curl").select();
      $("status").textContent = "Selected the curl command below: press Ctrl+C to copy it.";
    }
  });

  // ------------------------------------------------------------------ request

  function request(path) {
    const headers = {};
    if (keyInput.value) headers.Authorization = "Bearer " + keyInput.value;
    let body;
    if (source() === "image") {
      const f = chosenFile();
      if (!f) throw new Error("choose or drop a picture first");
      body = new FormData();
      body.append("image", f, f.name);
    } else {
      body = boundaryBody();
      headers["Content-Type"] = "application/json";
    }
    return fetch(path + queryString(), { method: "POST", headers: headers, body: body });
  }

  async function problemOf(r) {
    // The service's RFC 9457 problem, or what stands in for it (a proxy's page, say).
    const type = r.headers.get("content-type") || "";
    if (type.includes("json")) {
      try { return await r.json(); } catch (err) { /* fall through */ }
    }
    const text = await r.text();
    return { status: r.status, code: "http_" + r.status, detail: text.slice(0, 300) || r.statusText };
  }

  form.addEventListener("submit", async (e) => {
    e.preventDefault();
    const button = $("plan");
    button.disabled = true;
    clearResult();
    $("status").textContent = "Planning…";
    try {
      // Both at once: the answer and its picture come from the same computation.
      const pending = request("v1/grasp");
      const picture = request("v1/grasp/overlay");
      picture.catch(() => null);
      const answer = await pending;
      if (!answer.ok) {
        showProblem(await problemOf(answer), answer.headers.get("x-request-id"));
        return;
      }
      const data = await answer.json();
      showResult(data);
      const png = await picture;
      if (png.ok) {
        if (overlayUrl) URL.revokeObjectURL(overlayUrl);
        overlayUrl = URL.createObjectURL(await png.blob());
        $("overlay").src = overlayUrl;
        $("overlay-box").hidden = false;
      }
    } catch (err) {
      showProblem({ code: "page_error", detail: err.message }, null);
    } finally {
      button.disabled = false;
    }
  });

  // ------------------------------------------------------------------ result

  function clearResult() {
    $("problem").hidden = true;
    $("summary").hidden = true;
    $("summary").replaceChildren();
    $("tables").replaceChildren();
    $("overlay-box").hidden = true;
    $("raw-box").hidden = true;
  }

  function showProblem(p, requestId) {
    const box = $("problem");
    box.replaceChildren();
    const head = document.createElement("p");
    const code = document.createElement("code");
    code.textContent = p.code || "error";
    head.append((p.status ? p.status + " " : "") + (p.title ? p.title + " " : ""), code);
    const detail = document.createElement("p");
    detail.className = "detail";
    detail.textContent = p.detail || "";
    box.append(head, detail);
    const id = p.request_id || requestId;
    if (id) {
      const small = document.createElement("p");
      small.className = "hint";
      small.textContent = "request id " + id;
      box.append(small);
    }
    box.hidden = false;
    $("status").textContent = "The service refused the request: " + (p.detail || p.code);
  }

  function fmt(x, digits) {
    if (typeof x !== "number") return x === null || x === undefined ? "" : String(x);
    const text = Number.isInteger(x) ? String(x) : x.toFixed(digits === undefined ? 2 : digits);
    return /^-0(\.0*)?$/.test(text) ? text.slice(1) : text; // no "-0.000"
  }

  function add(dl, term, value) {
    const dt = document.createElement("dt");
    dt.textContent = term;
    const dd = document.createElement("dd");
    dd.textContent = value;
    dd.dataset.term = term;
    dl.append(dt, dd);
  }

  function table(caption, head, rows, cls) {
    const t = document.createElement("table");
    if (cls) t.className = cls;
    const c = document.createElement("caption");
    c.textContent = caption;
    const thead = document.createElement("thead");
    const hr = document.createElement("tr");
    for (const h of head) {
      const th = document.createElement("th");
      th.scope = "col";
      th.textContent = h;
      hr.appendChild(th);
    }
    thead.appendChild(hr);
    const tbody = document.createElement("tbody");
    for (const row of rows) {
      const tr = document.createElement("tr");
      for (const cell of row) {
        const td = document.createElement("td");
        td.textContent = cell;
        tr.appendChild(td);
      }
      tbody.appendChild(tr);
    }
    t.append(c, thead, tbody);
    return t;
  }

  // With a calibration each contact has `world`: {point: [X, Y] (mm), normal: [nx, ny]}.
  const WORLD_HEAD = ["X mm", "Y mm", "normal X", "normal Y"];

  function worldCells(c) {
    const w = c.world || {};
    const p = w.point || [], n = w.normal || [];
    return [fmt(p[0], 3), fmt(p[1], 3), fmt(n[0], 3), fmt(n[1], 3)];
  }

  // Each contact's independent region: where along the boundary its finger may land.
  function regionHead(result) {
    const unit = result.units || "px";
    return ["region " + unit, "region start", "region end"];
  }

  function regionCells(c) {
    const r = c.region || {};
    return [fmt(r.length, 2), fmt(r.start, 2), fmt(r.end, 2)];
  }

  function contactsTable(result, caption) {
    const contacts = result.contacts || [];
    const world = contacts.some((c) => c.world);
    const regions = contacts.some((c) => c.region);
    const head = ["#", "index", "x px", "y px", "normal x", "normal y", "sign"]
      .concat(world ? WORLD_HEAD : []).concat(regions ? regionHead(result) : []);
    const rows = contacts.map((c, i) => [String(i + 1), fmt(c.index), fmt(c.point[0]), fmt(c.point[1]),
      fmt(c.normal[0], 3), fmt(c.normal[1], 3), c.sign > 0 ? "+" : "−"]
      .concat(world ? worldCells(c) : []).concat(regions ? regionCells(c) : []));
    return table(caption, head, rows, "contacts");
  }

  function describe(result, dl) {
    add(dl, "found", result.found ? "yes" : "no");
    if (result.found) {
      add(dl, "condition", result.condition || "");
    } else {
      add(dl, "reason", result.reason || "");
      if (result.reason_code !== undefined) add(dl, "reason_code", result.reason_code || "");
    }
    if (result.quality) {
      const q = result.quality;
      add(dl, "epsilon", fmt(q.epsilon, 4));
      if (q.region_epsilon !== undefined) add(dl, "region epsilon", fmt(q.region_epsilon, 4));
      // The significance and the measurement behind it (docs/robust.md).
      if (q.closure_probability !== undefined) add(dl, "P(force closure)", fmt(q.closure_probability, 3));
      if (q.normal_sigma_deg !== undefined) add(dl, "normal uncertainty", fmt(q.normal_sigma_deg, 2) + "°");
      if (q.noise_px !== undefined) add(dl, "boundary noise", fmt(q.noise_px, 3) + " px");
    }
    if (result.search) {
      add(dl, "tested", fmt(result.search.tested) + " of " + fmt(result.search.candidates) + " candidates (" +
        fmt(result.search.boundary_points) + " boundary points)");
    }
    if (result.center_of_mass_world) {
      // With a calibration: in the part's plane (mm), the picture's pixel beside it.
      add(dl, "centre of mass", result.center_of_mass_world.map((v) => fmt(v, 3)).join(", ") + " mm" +
        (result.center_of_mass ? " (" + result.center_of_mass.map((v) => fmt(v)).join(", ") + " px)" : ""));
    } else if (result.center_of_mass) {
      add(dl, "centre of mass", result.center_of_mass.map((v) => fmt(v)).join(", ") + " px");
    }
  }

  function pictureSummary(data) {
    // objects=all: what happened to the picture's parts, worded as the overlay's caption
    // (dualgrasp/_overlay.py, picture_summary); null for a single part.
    const planned = (data.objects || []).filter((obj) => obj.found !== undefined);
    if (!data.object || !planned.length) return null;
    const grasped = planned.filter((obj) => obj.found).length;
    let text = grasped + " of " + planned.length + (planned.length === 1 ? " part" : " parts") +
      (data.objects_truncated ? " (more not planned)" : "") + " grasped";
    const codes = new Map();
    for (const obj of planned) {
      if (!obj.found) codes.set(String(obj.reason_code), (codes.get(String(obj.reason_code)) || 0) + 1);
    }
    if (codes.size) text += "; no grasp: " + [...codes].map(([code, n]) => n + " " + code).join(", ");
    return { text: text, grasped: grasped, planned: planned.length };
  }

  function showResult(data) {
    const dl = $("summary");
    describe(data, dl);
    dl.hidden = false;
    const tables = $("tables");
    if ((data.contacts || []).length) tables.appendChild(contactsTable(data, "Contacts"));
    // The next best grasps (alternatives=K), best first
    (data.alternatives || []).forEach((alt, k) => {
      tables.appendChild(contactsTable(alt, "Next best grasp " + (k + 1) + " (" + alt.condition +
        "), epsilon " + fmt(alt.quality.epsilon, 4) + ", region epsilon " +
        fmt(alt.quality.region_epsilon, 4) + ", P(force closure) " +
        fmt(alt.quality.closure_probability, 3)));
    });
    // The parts of the picture (`objects`): one row each; with objects=all every entry also
    // has its own grasp (`found`, `contacts`, ...), shown under it.
    if (Array.isArray(data.objects) && data.objects.length) {
      const planned = data.object ? data.object.id : null;
      const rows = data.objects.map((obj) => [fmt(obj.id) + (obj.id === planned ? " (planned)" : ""),
        (obj.bbox || []).map((v) => fmt(v)).join(", "), fmt(obj.area),
        obj.touches_border ? "yes" : "no",
        obj.found === undefined ? "" : (obj.found ? "yes" : "no: " + (obj.reason_code || ""))]);
      tables.appendChild(table("Parts" + (data.objects_truncated ? " (first ones only)" : ""),
        ["id", "bbox x, y, w, h px", "area px²", "cut by the frame", "grasp"], rows, "parts"));
      data.objects.filter((obj) => obj.found !== undefined).forEach((obj) => {
        const sub = document.createElement("dl");
        sub.className = "summary";
        describe(obj, sub);
        const h = document.createElement("h3");
        h.textContent = "Part " + obj.id;
        tables.append(h, sub);
        if ((obj.contacts || []).length) tables.appendChild(contactsTable(obj, "Contacts of part " + obj.id));
      });
    }
    const timings = Object.entries(data.timings_ms || {});
    if (timings.length) tables.appendChild(table("Timings (ms)", timings.map((t) => t[0]), [timings.map((t) => fmt(t[1], 2))], "timings"));
    $("raw").textContent = JSON.stringify(data, null, 2);
    $("raw-box").hidden = false;
    const s = $("status");
    s.replaceChildren();
    const strong = document.createElement("span");
    const picture = pictureSummary(data);
    if (picture) {
      // Several parts: the headline is the picture's, the planned part's verdict follows.
      strong.className = picture.grasped === picture.planned ? "found"
        : (picture.grasped ? "partial" : "notfound");
      strong.textContent = picture.text;
      s.append(strong, ". Planned part " + data.object.id + ": " + (data.found
        ? "grasp (" + data.condition + "), epsilon " + fmt(data.quality.epsilon, 4) + "."
        : "no grasp [" + (data.reason_code || "") + "]."));
    } else if (data.found) {
      strong.className = "found";
      strong.textContent = "Grasp found";
      s.append(strong, " (" + data.condition + "), epsilon " + fmt(data.quality.epsilon, 4) +
        ", region epsilon " + fmt(data.quality.region_epsilon, 4) +
        ", P(force closure) " + fmt(data.quality.closure_probability, 3) + ".");
    } else {
      strong.className = "notfound";
      strong.textContent = "No grasp";
      s.append(strong, ": " + (data.reason || "") + (data.reason_code ? " [" + data.reason_code + "]" : ""));
    }
  }

  loadParameters();
})();
