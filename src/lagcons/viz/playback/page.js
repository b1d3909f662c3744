(async function () {
  const manifest = JSON.parse(document.getElementById("lagcons-manifest").textContent);
  const status = document.getElementById("lagcons-status");
  const pane = document.getElementById("meshcat-pane");
  // everything drawn over the canvas (MeshCat's panel too: it goes into the pane's parent)
  // is positioned in this stage, the size of the canvas
  const stage = document.getElementById("lagcons-stage");
  const viewer = new MeshCat.Viewer(pane);
  window.viewer = viewer;
  // MeshCat's own axes and control panel: hidden unless asked (page option or #controls=1)
  const controls = !!manifest.controls ||
    new URLSearchParams(location.hash.slice(1)).get("controls") === "1";
  viewer.set_property(["Axes"], "visible", controls);
  viewer.gui.domElement.style.display = controls ? "" : "none";
  let meshes = {};
  let deferred = null;  // the live scene's set_animation, applied once the scene is complete
  const handle = viewer.handle_command.bind(viewer);
  viewer.handle_command = function (cmd) {
    if (cmd.type === "lagcons_meshes") { meshes = cmd.meshes; return; }
    if (cmd.type === "set_object" && cmd.object.geometries) {
      for (const g of cmd.object.geometries) {
        if (typeof g.data === "string" && g.data.startsWith("__REF__")) {
          g.data = meshes[g.data.slice(__REFLEN__)];  // the loader copies the arrays
        }
      }
    }
    if (cmd.type === "set_animation") {
      // The page sets the arrows' visibility itself, from the same frame as the overlay
      // (the clip's float32 key times land just after an exact switch time: the arrows
      // lagged one frame behind the graph there).
      cmd.animations = cmd.animations
        .map(a => a.path.indexOf("/lagcons/edges/") < 0 ? a : {...a, clip: {...a.clip,
          tracks: a.clip.tracks.filter(tr => tr.name !== ".visible")}})
        .filter(a => a.clip.tracks.length > 0);
      cmd.options = {...cmd.options, play: true, repetitions: manifest.loop ? Infinity : 1};
      // MeshCat binds each track to the object at its path when the animation loads; the
      // server replays its scene tree root first, before the objects the tracks animate
      if (deferred !== null) { deferred.animation = cmd; return; }
    }
    handle(cmd);
  };
  if (manifest.source === "websocket") {
    // the live viewer: the scene comes over MeshCat's websocket (the server replays it to
    // each new browser, then sends a text message: the scene is complete)
    deferred = {animation: null};
    await new Promise((resolve, reject) => {
      // "?lagcons": the server sends its text messages to lagcons pages only (MeshCat's
      // stock viewer, also served, expects binary messages)
      viewer.connect(`ws://${location.host}/?lagcons=1`);
      const socket = viewer.connection;
      socket.onmessage = (msg) => {
        if (typeof msg.data !== "string") { viewer.handle_command_message(msg); return; }
        const note = JSON.parse(msg.data);
        if (note.type === "lagcons_reload") location.reload();
        if (note.type === "lagcons_scene_end" && deferred !== null) {
          const anim = deferred.animation;
          deferred = null;
          if (anim === null) reject(new Error("the server sent no animation"));
          else { handle(anim); resolve(); }
        }
      };
      socket.onerror = () => reject(new Error("cannot reach the viewer's websocket"));
    });
  } else {
    const b64 = document.getElementById("lagcons-data").textContent.trim();
    const bin = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
    // a Response, not a Blob: Blob streams never finish in a sandboxed iframe (inline())
    const stream = new Response(bin).body.pipeThrough(new DecompressionStream("gzip"));
    const raw = new Uint8Array(await new Response(stream).arrayBuffer());
    const view = new DataView(raw.buffer);
    for (let at = 0; at < raw.length;) {
      const len = view.getUint32(at, true);
      viewer.handle_command_bytearray(raw.subarray(at + 4, at + 4 + len));
      at += 4 + len;
    }
    meshes = {};
  }
  const THREE = MeshCat.THREE;
  const animator = viewer.animator;
  // frame k is at page time frame_times[k] [s]: the fps grid and every switch instant
  const times = manifest.frame_times;
  const duration = times[times.length - 1];
  const overlay = document.getElementById("lagcons-overlay");
  const slider = document.getElementById("lagcons-time");
  const clock = document.getElementById("lagcons-clock");
  const playButton = document.getElementById("lagcons-play");
  const frameAt = (t) => {
    // the last frame at or before t (binary search; 1e-6 s: a seek to a frame's time lands on it)
    let lo = 0, hi = times.length - 1;
    while (lo < hi) {
      const mid = (lo + hi + 1) >> 1;
      if (times[mid] <= t + 1e-6) lo = mid; else hi = mid - 1;
    }
    return lo;
  };
  const now = () => animator.actions.reduce((m, a) => Math.max(m, a.time), 0);
  // labelled nodes: the robots, then the marks (the leader's sphere or ghost, issue 21)
  const marks = manifest.marks || [];
  const robotNodes = manifest.robots.map(r =>
    viewer.scene_tree.find(["lagcons", "robots", r.id]).object).concat(
    marks.map(m => viewer.scene_tree.find(m.path).object));
  const edgeNodes = manifest.edges.map(([i, j]) =>
    viewer.scene_tree.find(["lagcons", "edges", i + "_" + j]).object);
  const graphSets = manifest.graph_edges.map(list => new Set(list.map(([i, j]) => i + "_" + j)));
  const escape = s => String(s).replace(/&/g, "&amp;").replace(/</g, "&lt;");

  // ---- labels: one per robot, "i name" in its colour, above its bounding box
  const labels = manifest.robots.map((r, i) => {
    const el = document.createElement("div");
    el.className = "lagcons-label";
    el.id = "lagcons-label-" + i;
    el.dataset.robot = String(i);
    el.style.borderColor = r.colour;
    el.innerHTML = `<b style="color:${r.colour}">${i}</b> ${escape(r.name)}`;
    stage.appendChild(el);
    return el;
  }).concat(marks.map((m, k) => {
    const el = document.createElement("div");
    el.className = "lagcons-label";
    el.id = "lagcons-mark-" + k;
    el.style.borderColor = m.colour;
    el.innerHTML = `<b style="color:${m.colour}">${escape(m.tag)}</b> ${escape(m.text)}`;
    stage.appendChild(el);
    return el;
  }));
  function canvasRect() { return viewer.renderer.domElement.getBoundingClientRect(); }
  function placeLabels() {
    // above each robot on screen (centred on its projected box, at the box's top edge); a
    // label that would overlap one placed before it moves up (then down) by its height, so
    // that labels of a large fleet stay apart
    const rect = canvasRect();
    const placed = [];
    const wanted = robotNodes.map((node, i) => {
      const box = new THREE.Box3().setFromObject(node);
      let x0 = Infinity, x1 = -Infinity, y0 = Infinity;
      for (const cx of [box.min.x, box.max.x]) for (const cy of [box.min.y, box.max.y])
        for (const cz of [box.min.z, box.max.z]) {
          const v = new THREE.Vector3(cx, cy, cz).project(viewer.camera);
          x0 = Math.min(x0, v.x); x1 = Math.max(x1, v.x); y0 = Math.min(y0, -v.y);
        }
      return {i: i, x: ((x0 + x1) / 2 + 1) / 2 * rect.width, y: (1 + y0) / 2 * rect.height - 2};
    });
    // top of the screen first: a label pushed up meets only those above it
    wanted.sort((a, b) => a.y - b.y || a.i - b.i);
    const overlaps = (a, b) => a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;
    for (const w of wanted) {
      const el = labels[w.i];
      const lw = el.offsetWidth || 40, lh = el.offsetHeight || 16;
      // candidates nearest first: straight up or down by whole label heights, then sideways
      let best = null;
      for (let k = 0; k <= 8 && best === null; k++) {
        for (const dy of k === 0 ? [0] : [-k, k]) {
          for (const dx of [0, -0.55, 0.55]) {
            const x = w.x + dx * lw, y = w.y + dy * (lh + 2);
            const box = {x0: x - lw / 2, x1: x + lw / 2, y0: y - lh, y1: y};
            const inside = box.y0 >= 0 && box.y1 <= rect.height && box.x0 >= 0 &&
                           box.x1 <= rect.width;
            if (inside && !placed.some(p => overlaps(p, box))) { best = {x: x, y: y, box: box}; break; }
          }
          if (best !== null) break;
        }
      }
      if (best === null) {
        best = {x: w.x, y: w.y, box: {x0: w.x - lw / 2, x1: w.x + lw / 2, y0: w.y - lh, y1: w.y}};
      }
      placed.push(best.box);
      el.style.left = best.x + "px";
      el.style.top = best.y + "px";
    }
  }

  // ---- the arrows, the overlay and the slider follow one frame number
  let dragging = false;
  function sync() {
    const t = now(), f = frameAt(t), g = manifest.frame_graph[f];
    manifest.edges.forEach(([i, j], k) => { edgeNodes[k].visible = graphSets[g].has(i + "_" + j); });
    // the time shown is the animation's (poses interpolate between frames); the graph is the
    // one active at that time (every switch is a frame)
    const shown = (manifest.t0 + Math.min(Math.max(t, 0), duration)).toFixed(2);
    overlay.innerHTML = `${escape(manifest.title)} &nbsp; <i>t</i> = ${shown} s &nbsp; ` +
      `graph <b>G<sub>${g + 1}</sub></b>` +
      (manifest.delays ? ` &nbsp; ${manifest.delays}` : "");
    if (!dragging) slider.value = String(t);
    clock.textContent = `${shown} / ${(manifest.t0 + duration).toFixed(2)} s`;
    playButton.textContent = animator.playing ? "\u275a\u275a" : "\u25b6";
    viewer.set_dirty();
  }
  const update = animator.update.bind(animator);
  animator.update = function () { update(); if (animator.playing) sync(); };
  const seek = animator.seek.bind(animator);
  animator.seek = function (t) { seek(t); sync(); };
  const render = viewer.render.bind(viewer);
  viewer.render = function () { render(); placeLabels(); };

  // ---- camera: fitted to the fleet's box over the run, the window's shape, the page's bars
  const VIEWS = {iso: [0.45, -1.0, 0.75], front: [0.0, -1.0, 0.12], side: [1.0, 0.0, 0.12],
                 top: [0.0, -0.02, 1.0]};
  // "auto": the scene's choice (top for a fleet moving in horizontal planes, else iso)
  const opening = manifest.view === "auto" ? manifest.auto_view : manifest.view;
  let currentView = opening in VIEWS ? opening : "iso";
  let ortho = !!manifest.orthographic;
  // the two cameras, swapped into MeshCat's camera node (/Cameras/default/rotated/<object>)
  const perspective = viewer.camera;
  let orthographic = null;
  function useCamera(wantOrtho) {
    if (wantOrtho && orthographic === null) {
      orthographic = new THREE.OrthographicCamera(-1, 1, 1, -1, 0.01, 100);
    }
    const cam = wantOrtho ? orthographic : perspective;
    if (viewer.camera !== cam) {
      viewer.controls.dispose();  // the old camera's mouse handlers
      viewer.set_object(["Cameras", "default", "rotated"], cam);
      viewer.set_camera(cam);
    }
    return cam;
  }
  function fleetBox() {
    // in the scene's own frame (z up, as the camera placement below assumes): MeshCat turns
    // the scene to y up, and whether that turn is in the world matrices depends on whether
    // a frame was drawn before this fit (a race, which made the fit differ run to run)
    const box = new THREE.Box3(), saved = now();
    const group = viewer.scene_tree.find(["lagcons", "robots"]).object;
    viewer.scene.updateMatrixWorld(true);
    for (let k = 0; k <= 12; k++) {
      seek(duration * k / 12);
      group.updateMatrixWorld(true);
      box.union(new THREE.Box3().setFromObject(group));
    }
    seek(saved);
    return box.applyMatrix4(viewer.scene.matrixWorld.clone().invert());
  }
  let box = null, lastFit = {};
  function reserved() {
    // pixels kept free at the top (legend, collapsed panel, labels) and bottom (bar, overlay)
    const rect = canvasRect();
    const bar = document.getElementById("lagcons-bar").getBoundingClientRect();
    const legend = document.getElementById("lagcons-legend").getBoundingClientRect();
    const over = overlay.getBoundingClientRect();
    return {top: Math.max(legend.bottom - rect.top, 30) + 24,
            bottom: rect.bottom - Math.min(bar.top, over.top || bar.top - 20) + 6};
  }
  function liftEdges() {
    // the arrows fly above the whole fleet (its box over the run, from the meshes), so that
    // no arm hides a head; manifest.edge_z is the arrows' height as built [m]
    if (!manifest.edge_lift) return;
    const dz = Math.max(0, box.max.z + manifest.edge_margin - manifest.edge_z);
    handle({type: "set_transform", path: "/lagcons/edges",
            matrix: [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, dz, 1]});
    edgeLift = dz;
  }
  let edgeLift = 0;
  function fit(name) {
    currentView = name;
    if (box === null) { box = fleetBox(); liftEdges(); }
    const cam = useCamera(ortho);
    const size = viewer.renderer.getSize(new THREE.Vector2());
    const W = size.x, H = size.y, keep = reserved();
    const d = new THREE.Vector3(...VIEWS[name]).normalize();
    const f = d.clone().negate();
    const r = new THREE.Vector3().crossVectors(f, new THREE.Vector3(0, 0, 1));
    if (r.length() < 1e-6) r.set(1, 0, 0);
    r.normalize();
    const u = new THREE.Vector3().crossVectors(r, f).normalize();
    const c = box.getCenter(new THREE.Vector3());
    // the box's centre projects to the middle of the band between the bars (a view offset
    // shifts the picture down by (top - bottom) / 2), and the box fills the band
    const band = Math.max(0.15, (H - keep.top - keep.bottom) / H);
    cam.setViewOffset(W, H, 0, (keep.bottom - keep.top) / 2, W, H);
    const corners = [];
    for (const x of [box.min.x, box.max.x]) for (const y of [box.min.y, box.max.y])
      for (const z of [box.min.z, box.max.z]) corners.push(new THREE.Vector3(x, y, z).sub(c));
    let D = 0;
    if (cam.isOrthographicCamera) {
      // half the view's height [m]: the box's extent across the view fills the band
      let ex = 0, ey = 0, ez = 0;
      for (const rel of corners) {
        ex = Math.max(ex, Math.abs(rel.dot(r)));
        ey = Math.max(ey, Math.abs(rel.dot(u)));
        ez = Math.max(ez, Math.abs(rel.dot(d)));
      }
      const hh = Math.max(ey / (band * 0.96), ex / (0.94 * W / H), 1e-3);
      Object.assign(cam, {left: -hh * W / H, right: hh * W / H, top: hh, bottom: -hh, zoom: 1});
      D = ez + box.min.distanceTo(box.max) + 1e-3;  // outside the box: nothing is clipped
    } else {
      const half = Math.tan(cam.fov * Math.PI / 360);
      const ty = half * band * 0.96, tx = half * (W / H) * 0.94;
      for (const rel of corners) {
        const along = rel.dot(d);
        D = Math.max(D, along + Math.abs(rel.dot(r)) / tx, along + Math.abs(rel.dot(u)) / ty);
      }
    }
    const pos = c.clone().addScaledVector(d, D);
    // the camera lives in a node rotated to y-up: world (x, y, z) -> local (x, z, -y)
    lastFit = {view: name, camera: cam.type, size: [W, H], reserved: keep, distance: D,
               calls: (lastFit.calls || 0) + 1};
    cam.position.set(pos.x, pos.z, -pos.y);
    viewer.controls.target.set(c.x, c.z, -c.y);
    cam.near = Math.max(1e-3, D / 200);
    cam.far = D * 20;
    cam.updateProjectionMatrix();
    viewer.controls.update();
    viewer.set_dirty();
    document.querySelectorAll("#lagcons-views button").forEach(b => {
      b.classList.toggle("on", b.dataset.view === name);
    });
    orthoBox.checked = ortho;
  }
  viewer.camera.fov = manifest.fov;
  viewer.camera.updateProjectionMatrix();
  // MeshCat sizes the canvas on load, at its first frame and on every resize (and changes
  // only an orthographic camera's right edge): each size change refits the camera
  let fixedSize = null;  // [w, h] of the URL's w= and h=
  const setPaneSize = Object.getPrototypeOf(viewer).set_3d_pane_size;
  viewer.set_3d_pane_size = (w, h) => {
    setPaneSize.call(viewer, w || (fixedSize && fixedSize[0]) || undefined,
                     h || (fixedSize && fixedSize[1]) || undefined);
    if (box !== null) fit(currentView);
  };
  const orthoBox = document.getElementById("lagcons-ortho");
  orthoBox.addEventListener("change", () => { ortho = orthoBox.checked; fit(currentView); });

  // ---- the control bar: play/pause, a full-width time slider, speeds, loop, views
  slider.max = String(duration);
  slider.step = String(1 / manifest.fps);
  slider.addEventListener("input", () => {
    dragging = true;
    animator.pause();
    const t = parseFloat(slider.value);
    animator.seek(t);
    animator.display_progress(t);
    dragging = false;
  });
  playButton.addEventListener("click", () => {
    if (animator.playing) { animator.pause(); }
    else {
      if (now() >= duration - 1e-9) animator.seek(0);
      animator.play();
    }
    sync();
  });
  const speed = document.getElementById("lagcons-speed");
  speed.addEventListener("change", () => { animator.mixer.timeScale = parseFloat(speed.value); });
  const loop = document.getElementById("lagcons-loop");
  loop.checked = !!manifest.loop;
  loop.addEventListener("change", () => {
    for (const a of animator.actions) a.repetitions = loop.checked ? Infinity : 1;
  });
  document.querySelectorAll("#lagcons-views button").forEach(b => {
    b.addEventListener("click", () => fit(b.dataset.view));
  });

  function state(t) {
    viewer.render();
    const size = new THREE.Vector2();
    viewer.renderer.getSize(size);
    const rect = canvasRect();
    const robots = manifest.robots.map((r, i) => {
      const node = robotNodes[i];
      let all = 0, shown = 0;
      node.traverse(o => { if (o.isMesh) all++; });
      node.traverseVisible(o => { if (o.isMesh) shown++; });
      const box = new THREE.Box3().setFromObject(node);
      let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
      for (const cx of [box.min.x, box.max.x]) for (const cy of [box.min.y, box.max.y])
        for (const cz of [box.min.z, box.max.z]) {
          const v = new THREE.Vector3(cx, cy, cz).project(viewer.camera);
          const px = (v.x + 1) / 2 * size.x, py = (1 - v.y) / 2 * size.y;
          x0 = Math.min(x0, px); x1 = Math.max(x1, px);
          y0 = Math.min(y0, py); y1 = Math.max(y1, py);
        }
      const lr = labels[i].getBoundingClientRect();
      return {id: r.id, name: r.name, meshes: all, visible_meshes: shown,
              screen_box: [x0, y0, x1, y1].map(Math.round),
              label: {text: labels[i].textContent,
                      box: [lr.left - rect.left, lr.top - rect.top, lr.right - rect.left,
                            lr.bottom - rect.top].map(Math.round)}};
    });
    const edges = manifest.edges.filter((e, k) => {
      let o = edgeNodes[k], on = true;
      for (; o; o = o.parent) on = on && o.visible;
      return on;
    });
    const f = frameAt(t);
    // the marks (the leader): where the node is drawn and its label
    const n = manifest.robots.length;
    const markState = marks.map((m, k) => {
      const p = new THREE.Vector3();
      robotNodes[n + k].getWorldPosition(p);
      const v = p.project(viewer.camera), lr = labels[n + k].getBoundingClientRect();
      return {text: labels[n + k].textContent,
              screen: [(v.x + 1) / 2 * size.x, (1 - v.y) / 2 * size.y].map(Math.round),
              label: [lr.left - rect.left, lr.top - rect.top, lr.right - rect.left,
                      lr.bottom - rect.top].map(Math.round)};
    });
    // the panel's extent: its element and everything drawn inside it (collapsed: the button)
    let panel = viewer.gui.domElement.getBoundingClientRect();
    for (const el of [viewer.gui.domElement, ...viewer.gui.domElement.querySelectorAll("*")]) {
      const b = el.getBoundingClientRect();
      if (b.width > 0 && b.height > 0 && getComputedStyle(el).visibility !== "hidden") {
        panel = panel.width > 0 && panel.height > 0 ? new DOMRect(
          Math.min(panel.left, b.left), Math.min(panel.top, b.top),
          Math.max(panel.right, b.right) - Math.min(panel.left, b.left),
          Math.max(panel.bottom, b.bottom) - Math.min(panel.top, b.top)) : b;
      }
    }
    return {time: t, frame: f, graph: manifest.frame_graph[f],
            graph_name: "G" + (manifest.frame_graph[f] + 1), robots: robots, edges: edges,
            marks: markState,
            size: [size.x, size.y], overlay: overlay.textContent, view: currentView,
            camera: viewer.camera.type, source: manifest.source,
            panel: [panel.left - rect.left, panel.top - rect.top, panel.right - rect.left,
                    panel.bottom - rect.top].map(Math.round),
            panel_open: !viewer.gui.closed,
            panel_shown: getComputedStyle(viewer.gui.domElement).display !== "none",
            axes_shown: viewer.scene_tree.find(["Axes"]).object.visible,
            edge_lift: edgeLift, status: status.hidden ? "" : status.textContent,
            fit: lastFit};
  }
  function seekFromHash() {
    const args = new URLSearchParams(location.hash.slice(1));
    const w = parseInt(args.get("w")), h = parseInt(args.get("h"));
    if (w > 0 && h > 0) {
      stage.style.width = w + "px"; stage.style.height = h + "px";
      // the viewer resizes to the window on load and on resize: keep w x h instead
      fixedSize = [w, h];
      viewer.set_3d_pane_size(w, h);
    }
    for (const part of (args.get("hide") || "").split(",")) {
      if (part === "robots" || part === "edges") {
        viewer.scene_tree.find(["lagcons", part]).object.visible = false;
      }
    }
    const wanted = args.get("view"), flat = args.get("ortho");
    if (flat === "1" || flat === "0") ortho = flat === "1";
    const auto = manifest.auto_view in VIEWS ? manifest.auto_view : "iso";
    fit(wanted === "auto" ? auto : wanted in VIEWS ? wanted : currentView);
    const t = parseFloat(args.get("t"));
    if (!isFinite(t)) return false;
    animator.pause();
    animator.seek(t);
    animator.display_progress(t);
    const s = state(t);
    document.getElementById("lagcons-state").textContent = JSON.stringify(s);
    document.body.dataset.lagconsReady = "1";
    return true;
  }
  window.lagconsState = state;
  window.lagconsFit = fit;
  status.hidden = true;  // the scene is there: no more "loading", and the bar works
  document.body.classList.remove("lagcons-loading");
  if (!seekFromHash()) {
    if (!manifest.autoplay) animator.pause();
    sync();
    document.getElementById("lagcons-state").textContent = JSON.stringify(state(now()));
    document.body.dataset.lagconsReady = "1";
  }
  window.addEventListener("hashchange", seekFromHash);
})().catch(e => {
  // said on the page, not only in the console: an empty grid would look like a scene
  const status = document.getElementById("lagcons-status");
  status.hidden = false;
  status.classList.add("lagcons-error");
  status.textContent = "The scene could not be shown: " +
    String(e && e.message || e).replace(/\.+$/, "") +
    ". The page may be cut short or damaged: export it again (lagcons.export_html).";
  document.getElementById("lagcons-state").textContent = JSON.stringify({error: String(e)});
  document.body.dataset.lagconsReady = "error";
});
