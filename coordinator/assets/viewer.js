// The report's 3-D replay: the champion's episode in three.js (z up), with play, pause, a time
// slider and an orbiting camera (drag to turn, wheel to zoom) that follows the robot.
(function () {
  const D = JSON.parse(document.getElementById('replay-data').textContent);
  const canvas = document.getElementById('view');
  const status = { frames: D.frames.length, drawn: 0 };
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setSize(canvas.width, canvas.height, false);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xdee8f2);
  const camera = new THREE.PerspectiveCamera(40, canvas.width / canvas.height, 0.01, 500);
  camera.up.set(0, 0, 1);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x667755, 1.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.6);
  sun.position.set(-3, -4, 8);
  scene.add(sun);

  // How far the scene reaches from the focus at the start: the camera's distance follows.
  const f0 = D.frames[0];
  let reach = 0.3;
  D.parts.forEach((p, i) => {
    const q = f0.poses[i];
    const d = Math.hypot(q[0] - f0.focus[0], q[1] - f0.focus[1], q[2] - f0.focus[2]);
    const size = p.kind === 'box' ? Math.hypot(...p.dims) : p.dims[0] + (p.dims[1] || 0);
    reach = Math.max(reach, Math.min(d + size, 3));
  });
  if (D.ground !== null) {
    const rough = reach / 4, decade = Math.pow(10, Math.floor(Math.log10(rough)));
    const spacing = [1, 2, 2.5, 5, 10].map((m) => m * decade).find((s) => s >= rough);
    const size = Math.ceil(reach * 16 / spacing) * spacing;
    const grid = new THREE.GridHelper(size, Math.round(size / spacing), 0x8a9080, 0x9aa090);
    grid.rotation.x = Math.PI / 2;
    grid.position.z = D.ground + 0.0005;
    scene.add(grid);
    const plane = new THREE.Mesh(new THREE.PlaneGeometry(size, size),
      new THREE.MeshStandardMaterial({ color: 0xc8cdbe }));
    plane.position.z = D.ground;
    scene.add(plane);
  }
  const meshes = D.parts.map((p) => {
    let g;
    if (p.kind === 'box') g = new THREE.BoxGeometry(2 * p.dims[0], 2 * p.dims[1], 2 * p.dims[2]);
    else if (p.kind === 'ball') g = new THREE.SphereGeometry(p.dims[0], 24, 16);
    else if (p.kind === 'capsule') g = new THREE.CapsuleGeometry(p.dims[0], 2 * p.dims[1], 8, 20).rotateX(Math.PI / 2);
    else g = new THREE.CylinderGeometry(p.dims[0], p.dims[0], 2 * p.dims[1], 24).rotateX(Math.PI / 2);
    const m = new THREE.MeshStandardMaterial({ color: p.color, roughness: 0.7,
      transparent: p.alpha < 1, opacity: p.alpha });
    const mesh = new THREE.Mesh(g, m);
    scene.add(mesh);
    return mesh;
  });

  const orbit = { azimuth: -1.9, elevation: 0.42, distance: 1.15 * reach / Math.tan(0.35) };
  let index = 0, playing = true, clock = 0, last = null;
  const scrub = document.getElementById('scrub');
  const play = document.getElementById('play');
  const label = document.getElementById('clock');
  scrub.max = D.frames.length - 1;
  scrub.addEventListener('input', () => { index = +scrub.value; clock = D.frames[index].t; draw(); });
  play.addEventListener('click', () => { playing = !playing; play.textContent = playing ? 'Pause' : 'Play'; });
  let drag = null;
  canvas.addEventListener('pointerdown', (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener('pointerup', () => { drag = null; });
  canvas.addEventListener('pointermove', (e) => {
    if (!drag) return;
    orbit.azimuth -= (e.clientX - drag[0]) * 0.01;
    orbit.elevation = Math.max(-0.1, Math.min(1.5, orbit.elevation + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY];
    draw();
  });
  canvas.addEventListener('wheel', (e) => { e.preventDefault(); orbit.distance *= e.deltaY > 0 ? 1.1 : 1 / 1.1; draw(); });

  function draw() {
    const f = D.frames[index];
    f.poses.forEach((q, i) => {
      meshes[i].position.set(q[0], q[1], q[2]);
      meshes[i].quaternion.set(q[3], q[4], q[5], q[6]);
    });
    const target = new THREE.Vector3(f.focus[0], f.focus[1], f0.focus[2]);
    const c = Math.cos(orbit.elevation);
    camera.position.set(target.x + orbit.distance * c * Math.cos(orbit.azimuth),
      target.y + orbit.distance * c * Math.sin(orbit.azimuth),
      target.z + orbit.distance * Math.sin(orbit.elevation));
    camera.lookAt(target);
    renderer.render(scene, camera);
    label.textContent = 't = ' + f.t.toFixed(2) + ' s';
    scrub.value = index;
    status.drawn += 1;
  }

  // What the 3-D view shows, for the browser test to find each body in a screenshot: the
  // frame drawn (its time and index), the box of the canvas's picture on the page (CSS pixels,
  // inside its border) and the camera's projection x view matrix (column-major), which takes a
  // point of the replay's world to clip space.
  function view() {
    const r = canvas.getBoundingClientRect();
    const m = new THREE.Matrix4().multiplyMatrices(camera.projectionMatrix, camera.matrixWorldInverse);
    const box = [r.left + scrollX + canvas.clientLeft, r.top + scrollY + canvas.clientTop,
      canvas.clientWidth, canvas.clientHeight];
    return { t: D.frames[index].t, index, box, matrix: m.elements };
  }

  function tick(now) {
    if (last !== null && playing && D.frames.length > 1) {
      clock += (now - last) / 1000;
      const end = D.frames[D.frames.length - 1].t;
      if (clock > end) clock = 0;
      let i = 0;
      while (i + 1 < D.frames.length && D.frames[i + 1].t <= clock) i++;
      index = i;
    }
    last = now;
    draw();
    requestAnimationFrame(tick);
  }
  draw();
  // A link to a moment: `report.html#t=SECONDS` opens the replay paused at the last frame at or
  // before that time, set on the slider as a person would set it.
  const moment = /(?:^#|&)t=([0-9.]+)/.exec(location.hash);
  if (moment) {
    playing = false;
    play.textContent = 'Play';
    let i = 0;
    while (i + 1 < D.frames.length && D.frames[i + 1].t <= +moment[1] + 1e-9) i++;
    scrub.value = i;
    scrub.dispatchEvent(new Event('input'));
  }
  status.view = view();
  status.plotPaths = document.querySelectorAll('#plot svg path, #plot svg polyline, #plot svg line').length;
  status.networkNodes = document.querySelectorAll('#network svg rect, #network svg ellipse, #network svg circle').length;
  status.errors = window.reportErrors;
  document.getElementById('status').textContent = 'report-status ' + JSON.stringify(status);
  requestAnimationFrame(tick);
})();
