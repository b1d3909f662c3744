(async function () {
  const manifest = JSON.parse(document.getElementById("lagcons-manifest").textContent);
  const viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
  window.viewer = viewer;
  let meshes = {};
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
    handle(cmd);
  };
  const b64 = document.getElementById("lagcons-data").textContent.trim();
  const bin = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
  const stream = new Blob([bin]).stream().pipeThrough(new DecompressionStream("gzip"));
  const raw = new Uint8Array(await new Response(stream).arrayBuffer());
  const view = new DataView(raw.buffer);
  for (let at = 0; at < raw.length;) {
    const len = view.getUint32(at, true);
    viewer.handle_command_bytearray(raw.subarray(at + 4, at + 4 + len));
    at += 4 + len;
  }
  meshes = {};
  const overlay = document.getElementById("lagcons-overlay");
  const frameAt = (t) =>
    Math.max(0, Math.min(manifest.frames - 1, Math.floor(t * manifest.fps + 1e-6)));
  function state(t) {
    const THREE = MeshCat.THREE;
    viewer.render();
    const size = new THREE.Vector2();
    viewer.renderer.getSize(size);
    const robots = manifest.robots.map(r => {
      const node = viewer.scene_tree.find(["lagcons", "robots", r.id]).object;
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
      return {id: r.id, name: r.name, meshes: all, visible_meshes: shown,
              screen_box: [x0, y0, x1, y1].map(Math.round)};
    });
    const edges = manifest.edges.filter(([i, j]) => {
      let o = viewer.scene_tree.find(["lagcons", "edges", i + "_" + j]).object, on = true;
      for (; o; o = o.parent) on = on && o.visible;
      return on;
    });
    const f = frameAt(t);
    return {time: t, frame: f, graph: manifest.frame_graph[f], robots: robots, edges: edges,
            size: [size.x, size.y]};
  }
  function seekFromHash() {
    const args = new URLSearchParams(location.hash.slice(1));
    const w = parseInt(args.get("w")), h = parseInt(args.get("h"));
    if (w > 0 && h > 0) {
      const pane = document.getElementById("meshcat-pane");
      pane.style.width = w + "px"; pane.style.height = h + "px";
      // the viewer resizes to the window on load and on resize: keep w x h instead
      const resize = Object.getPrototypeOf(viewer).set_3d_pane_size;
      viewer.set_3d_pane_size = (ww, hh) => resize.call(viewer, ww || w, hh || h);
      viewer.set_3d_pane_size(w, h);
    }
    for (const part of (args.get("hide") || "").split(",")) {
      if (part === "robots" || part === "edges") {
        viewer.scene_tree.find(["lagcons", part]).object.visible = false;
      }
    }
    const t = parseFloat(args.get("t"));
    if (!isFinite(t)) return false;
    viewer.animator.pause();
    viewer.animator.seek(t);
    viewer.animator.display_progress(t);
    const s = state(t);
    document.getElementById("lagcons-state").textContent = JSON.stringify(s);
    document.body.dataset.lagconsReady = "1";
    return true;
  }
  window.lagconsState = state;
  if (!seekFromHash()) {
    viewer.gui.open();
    document.getElementById("lagcons-state").textContent = JSON.stringify(state(0));
    document.body.dataset.lagconsReady = "1";
  }
  window.addEventListener("hashchange", seekFromHash);
  (function tick() {
    const f = frameAt(viewer.animator.time);
    const g = manifest.frame_graph[f];
    overlay.textContent = `${manifest.title}   t = ${(f / manifest.fps).toFixed(2)} s   graph ${g}`;
    requestAnimationFrame(tick);
  })();
})().catch(e => {
  document.getElementById("lagcons-state").textContent = JSON.stringify({error: String(e)});
  document.body.dataset.lagconsReady = "error";
});
