// dsmloop's map viewer (docs/view.md). Draws a scene of format "dsmloop-view" version 1 (written by
// src/view/scene.cpp: sceneToJson) with three.js (Debian's libjs-three, the global THREE) and
// OrbitControls. The scene comes embedded (window.DSMLOOP_SCENE, `dsmloop view --html`) or from
// the server (`scene.json`; a live run announces new versions on `events`, server-sent events,
// and the page fetches the newest one when it has drawn the last: updates are dropped, never
// queued). window.dsmloopViewer.state holds what is drawn, also written as JSON into
// <pre id="dsmloop-state"> so that a headless browser's DOM shows it (tests/view).
(function () {
  'use strict';

  const COLOURS = {
    background: 0x1b1d22,
    keyframe: 0x4da3ff,
    window: 0xff9a2e,
    trajectory: 0xe8e05a,
    groundTruth: 0x3ccf6e,
    loop: 0xff3b6b,
    covisible: 0xb36bff,
    current: 0xffffff,
    tracked: 0x58f0ff,
  };

  const state = {
    ready: false,
    webgl: false,
    error: null,
    points: 0,
    keyframes: 0,
    window: 0,
    covisible: 0,
    tracked: 0,
    loops: 0,
    trajectory: 0,
    ground_truth: 0,
    current: false,
    frame_index: -1,
    finished: true,
    updates: 0,
    frames_rendered: 0,
  };
  window.dsmloopViewer = { state: state };

  const stateEl = document.getElementById('dsmloop-state');
  const infoEl = document.getElementById('info');
  function publishState() {
    if (stateEl) stateEl.textContent = JSON.stringify(state);
  }
  function fail(message) {
    state.error = String(message);
    infoEl.innerHTML = '<b>dsmloop view</b><br><span class="error">' + escapeHtml(state.error) + '</span>';
    publishState();
  }
  function escapeHtml(s) {
    return String(s).replace(/[&<>"']/g, (c) => ({ '&': '&amp;', '<': '&lt;', '>': '&gt;', '"': '&quot;', "'": '&#39;' })[c]);
  }

  function decode(b64) {
    const bin = atob(b64 || '');
    const bytes = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; ++i) bytes[i] = bin.charCodeAt(i);
    return bytes;
  }
  function floats(b64) {
    const bytes = decode(b64);
    return new Float32Array(bytes.buffer, 0, bytes.length / 4);
  }

  // --- renderer, camera, controls -------------------------------------------------------------
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(COLOURS.background);
  const view = new THREE.PerspectiveCamera(60, window.innerWidth / window.innerHeight, 0.001, 1e6);
  view.up.set(0, -1, 0); // the map's world is the first camera's: y points down
  let renderer = null;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
    renderer.setPixelRatio(window.devicePixelRatio || 1);
    renderer.setSize(window.innerWidth, window.innerHeight);
    document.body.appendChild(renderer.domElement);
    state.webgl = true;
  } catch (e) {
    state.webgl = false;
    state.error = 'no WebGL in this browser: ' + e.message;
  }
  const controls = renderer ? new THREE.OrbitControls(view, renderer.domElement) : null;
  if (controls) {
    controls.enableDamping = false;
    controls.screenSpacePanning = true;
    controls.addEventListener('change', render);
  }
  window.addEventListener('resize', () => {
    view.aspect = window.innerWidth / window.innerHeight;
    view.updateProjectionMatrix();
    if (renderer) renderer.setSize(window.innerWidth, window.innerHeight);
    render();
  });

  const layers = {}; // name -> THREE.Object3D
  const visible = { points: true, keyframes: true, window: true, covisible: true, trajectory: true, ground_truth: true, loops: true, current: true, tracked: true };
  let fitted = false;

  function render() {
    if (!renderer) return;
    renderer.render(scene, view);
    state.frames_rendered += 1;
    publishState();
  }

  function dispose(obj) {
    if (!obj) return;
    scene.remove(obj);
    obj.traverse((o) => {
      if (o.geometry) o.geometry.dispose();
      if (o.material) o.material.dispose();
    });
  }

  function setLayer(name, obj) {
    dispose(layers[name]);
    layers[name] = obj;
    if (obj) {
      obj.visible = visible[name];
      scene.add(obj);
    }
  }

  function lineOf(xyz, colour, loop) {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(xyz, 3));
    return new (loop ? THREE.LineLoop : THREE.Line)(g, new THREE.LineBasicMaterial({ color: colour }));
  }
  function segmentsOf(xyz, colour) {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(xyz, 3));
    return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: colour }));
  }

  // Frustum corners of a camera at depth d in its own frame: apex, then the image corners.
  function frustumShape(cam, d) {
    const w = cam.width > 0 ? cam.width : 640, h = cam.height > 0 ? cam.height : 480;
    const fx = cam.fx > 0 ? cam.fx : w, fy = cam.fy > 0 ? cam.fy : w;
    const cx = cam.fx > 0 ? cam.cx : w / 2, cy = cam.fy > 0 ? cam.cy : h / 2;
    const c = [[0, 0], [w, 0], [w, h], [0, h]].map(([u, v]) => new THREE.Vector3(((u - cx) / fx) * d, ((v - cy) / fy) * d, d));
    return [new THREE.Vector3(0, 0, 0)].concat(c);
  }
  const FRUSTUM_EDGES = [[0, 1], [0, 2], [0, 3], [0, 4], [1, 2], [2, 3], [3, 4], [4, 1]];

  // Line segments of the frusta of poses (7 floats each) whose indices are in `which`.
  function frusta(pose, which, shape, colour) {
    const out = new Float32Array(which.length * FRUSTUM_EDGES.length * 6);
    const q = new THREE.Quaternion(), t = new THREE.Vector3(), p = new THREE.Vector3();
    let k = 0;
    for (const i of which) {
      t.set(pose[7 * i], pose[7 * i + 1], pose[7 * i + 2]);
      q.set(pose[7 * i + 3], pose[7 * i + 4], pose[7 * i + 5], pose[7 * i + 6]);
      for (const [a, b] of FRUSTUM_EDGES) {
        for (const v of [shape[a], shape[b]]) {
          p.copy(v).applyQuaternion(q).add(t);
          out[k++] = p.x, out[k++] = p.y, out[k++] = p.z;
        }
      }
    }
    return segmentsOf(out, colour);
  }

  function extentOf(xyz) {
    const box = new THREE.Box3();
    const p = new THREE.Vector3();
    for (let i = 0; i + 2 < xyz.length; i += 3) box.expandByPoint(p.set(xyz[i], xyz[i + 1], xyz[i + 2]));
    return box;
  }

  function fit(box) {
    if (box.isEmpty()) return;
    const centre = box.getCenter(new THREE.Vector3());
    const size = Math.max(box.getSize(new THREE.Vector3()).length(), 1e-3);
    // From behind the first camera and above it (the world's -z and -y).
    view.position.copy(centre).add(new THREE.Vector3(0, -0.55 * size, -0.85 * size));
    view.near = size * 1e-4;
    view.far = size * 100;
    view.updateProjectionMatrix();
    if (controls) {
      controls.target.copy(centre);
      controls.update();
    } else {
      view.lookAt(centre);
    }
  }

  function draw(s) {
    if (!s || s.format !== 'dsmloop-view' || s.version !== 1) throw new Error('not a dsmloop-view scene of version 1');
    // Points, grey.
    const xyz = floats(s.points.xyz);
    const grey = decode(s.points.grey);
    const n = Math.min(xyz.length / 3, grey.length);
    const colours = new Float32Array(n * 3);
    for (let i = 0; i < n; ++i) colours[3 * i] = colours[3 * i + 1] = colours[3 * i + 2] = 0.25 + (0.75 * grey[i]) / 255;
    const pg = new THREE.BufferGeometry();
    pg.setAttribute('position', new THREE.BufferAttribute(xyz.subarray(0, 3 * n), 3));
    pg.setAttribute('color', new THREE.BufferAttribute(colours, 3));
    setLayer('points', new THREE.Points(pg, new THREE.PointsMaterial({ size: 2, sizeAttenuation: false, vertexColors: THREE.VertexColors })));

    // Keyframes as frusta; the window's in their own colour.
    const pose = floats(s.keyframes.pose);
    const nk = pose.length / 7;
    const centres = new Float32Array(nk * 3);
    for (let i = 0; i < nk; ++i) for (let k = 0; k < 3; ++k) centres[3 * i + k] = pose[7 * i + k];
    const traj = floats(s.trajectory.xyz);
    const box = extentOf(nk > 1 ? centres : traj);
    if (box.isEmpty() || box.getSize(new THREE.Vector3()).length() < 1e-6) box.union(extentOf(xyz));
    const size = Math.max(box.getSize(new THREE.Vector3()).length(), 1e-3);
    // Frusta about twice the median spacing of consecutive keyframes (so that a dense run does
    // not turn into a band), within [1/400, 1/60] of the scene's size.
    const gaps = [];
    for (let i = 1; i < nk; ++i) {
      const dx = centres[3 * i] - centres[3 * i - 3], dy = centres[3 * i + 1] - centres[3 * i - 2], dz = centres[3 * i + 2] - centres[3 * i - 1];
      gaps.push(Math.sqrt(dx * dx + dy * dy + dz * dz));
    }
    gaps.sort((a, b) => a - b);
    const spacing = gaps.length ? gaps[Math.floor(gaps.length / 2)] : size / 60;
    const depth = Math.min(size / 60, Math.max(size / 400, 2 * spacing));
    const shape = frustumShape(s.camera, depth);
    const inWindow = new Set(s.window || []), inCovisible = new Set(s.covisible || []);
    const others = [], win = [], cov = [];
    for (let i = 0; i < nk; ++i) (inWindow.has(i) ? win : inCovisible.has(i) ? cov : others).push(i);
    setLayer('keyframes', frusta(pose, others, shape, COLOURS.keyframe));
    setLayer('window', frusta(pose, win, shape, COLOURS.window));
    setLayer('covisible', frusta(pose, cov, shape, COLOURS.covisible));

    setLayer('trajectory', traj.length >= 6 ? lineOf(traj, COLOURS.trajectory) : null);
    const gt = floats(s.ground_truth.xyz);
    setLayer('ground_truth', gt.length >= 6 ? lineOf(gt, COLOURS.groundTruth) : null);

    // Loop edges between keyframe centres.
    const loops = (s.loops || []).filter(([a, b]) => a >= 0 && b >= 0 && a < nk && b < nk);
    const le = new Float32Array(loops.length * 6);
    loops.forEach(([a, b], k) => {
      for (let j = 0; j < 3; ++j) (le[6 * k + j] = centres[3 * a + j]), (le[6 * k + 3 + j] = centres[3 * b + j]);
    });
    // Drawn over everything else (a revisit's edges are short and lie among the frusta).
    let loopLines = null;
    if (loops.length) {
      loopLines = segmentsOf(le, COLOURS.loop);
      loopLines.material.depthTest = false;
      loopLines.renderOrder = 10;
    }
    setLayer('loops', loopLines);

    // A live run's latest frame: a larger white frustum.
    let current = null;
    if (s.current) current = frusta(floats(s.current), [0], frustumShape(s.camera, 2.5 * depth), COLOURS.current);
    setLayer('current', current);
    // ... and the points it was tracked against that are in its view, drawn over the map.
    const tracked = s.tracked ? floats(s.tracked.xyz) : new Float32Array(0);
    let trackedPoints = null;
    if (tracked.length >= 3) {
      const tg = new THREE.BufferGeometry();
      tg.setAttribute('position', new THREE.BufferAttribute(tracked, 3));
      trackedPoints = new THREE.Points(tg, new THREE.PointsMaterial({ color: COLOURS.tracked, size: 3, sizeAttenuation: false }));
      trackedPoints.material.depthTest = false;
      trackedPoints.renderOrder = 5;
    }
    setLayer('tracked', trackedPoints);

    state.points = n;
    state.keyframes = nk;
    state.window = win.length;
    state.covisible = cov.length;
    state.tracked = tracked.length / 3;
    state.loops = loops.length;
    state.trajectory = traj.length / 3;
    state.ground_truth = gt.length / 3;
    state.current = !!current;
    state.frame_index = s.frame_index;
    state.finished = s.finished;
    state.updates += 1;
    state.ready = true;
    state.error = state.webgl ? null : state.error;
    if (!fitted) {
      fit(box);
      fitted = true;
    }
    describe(s);
    render();
    publishState();
  }

  function describe(s) {
    const live = s.finished ? '' : ' &middot; <span class="live">live, frame ' + (s.frame_index + 1) + '</span>';
    const row = (name, colour, label, count) =>
      '<label><input type="checkbox" data-layer="' + name + '"' + (visible[name] ? ' checked' : '') + '>' +
      '<span class="swatch" style="background:#' + colour.toString(16).padStart(6, '0') + '"></span>' + label + ' ' + count + '</label>';
    infoEl.innerHTML =
      '<b>dsmloop view</b>' + live + '<br><span class="title">' + escapeHtml(s.title) + '</span><br>' +
      row('points', 0xbbbbbb, 'map points', state.points) +
      row('keyframes', COLOURS.keyframe, 'keyframes', state.keyframes) +
      row('window', COLOURS.window, 'window', state.window) +
      row('covisible', COLOURS.covisible, 'covisible', state.covisible) +
      (s.current ? row('tracked', COLOURS.tracked, 'tracked points', state.tracked) : '') +
      row('trajectory', COLOURS.trajectory, 'trajectory, poses', state.trajectory) +
      row('ground_truth', COLOURS.groundTruth, 'ground truth, poses', state.ground_truth) +
      row('loops', COLOURS.loop, 'loop edges', state.loops) +
      '<span class="note">' + escapeHtml(s.ground_truth.note || '') + '</span>' +
      (state.webgl ? '' : '<br><span class="error">' + escapeHtml(state.error) + '</span>');
    infoEl.querySelectorAll('input[data-layer]').forEach((box) =>
      box.addEventListener('change', () => {
        visible[box.dataset.layer] = box.checked;
        if (layers[box.dataset.layer]) layers[box.dataset.layer].visible = box.checked;
        render();
      }));
  }

  // --- where the scene comes from ---------------------------------------------------------------
  function fetchScene() {
    return fetch('scene.json', { cache: 'no-store' }).then((r) => {
      if (!r.ok) throw new Error('scene.json: HTTP ' + r.status);
      return r.json();
    });
  }

  if (window.DSMLOOP_SCENE) {
    try {
      draw(window.DSMLOOP_SCENE);
    } catch (e) {
      fail(e.message);
    }
  } else {
    // Served: scene.json now, and while the run goes on (a scene with finished: false, or none
    // yet) the event stream, which announces each new version; closed when the run has ended.
    let fetching = false, wanted = 0, drawn = -1, events = null;
    const follow = (live) => {
      if (live && !events && window.EventSource) {
        events = new EventSource('events');
        events.onmessage = (m) => {
          wanted = parseInt(m.data, 10) || wanted + 1;
          update();
        };
      } else if (!live && events) {
        events.close();
        events = null;
      }
    };
    const update = () => {
      if (fetching || wanted === drawn) return;
      fetching = true;
      const asked = wanted;
      fetchScene()
        .then((s) => {
          drawn = asked;
          if (s === null) {
            infoEl.innerHTML = '<b>dsmloop view</b><br>waiting for the run\'s first keyframes...';
            follow(true);
            return;
          }
          draw(s);
          follow(!s.finished);
        })
        .catch((e) => fail(e.message))
        .finally(() => {
          fetching = false;
          update(); // a newer version came while this one was drawn
        });
    };
    update();
  }
  publishState();
})();
