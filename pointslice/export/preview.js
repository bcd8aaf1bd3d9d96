// pointslice preview: one layer at a time from its Bezier segments, and the stack in 3-D.
// No libraries, no network. The data is the JSON in <script id="preview-data"> (see
// pointslice/export/html.py for its fields).
//
// View transform of the layer canvas (#plan), in CSS pixels from the canvas's top-left corner:
//   px = (x - cx) * scale + width / 2,   py = height / 2 - (y - cy) * scale
// with x, y in mm, (cx, cy) the view centre and scale in pixels per mm (w, h: a fixed canvas size). #state holds the
// current values (JSON) and the canvas's place on the page; the URL hash may set them:
//   #layer=K&cx=X&cy=Y&scale=S&w=W&h=H&press=ArrowRight,ArrowRight&yaw=A&pitch=B
(function () {
  'use strict';
  var errorsBox = document.getElementById('errors');
  var nErrors = 0;
  function report(msg) {
    nErrors += 1;
    errorsBox.textContent += msg + '\n';
    errorsBox.style.display = 'block';
    document.body.setAttribute('data-errors', String(nErrors));
  }
  window.addEventListener('error', function (e) {
    report('error: ' + e.message + ' (' + (e.filename || '') + ':' + (e.lineno || 0) + ')');
  });
  window.addEventListener('unhandledrejection', function (e) { report('unhandled rejection: ' + e.reason); });
  var consoleError = console.error;
  console.error = function () {
    report('console.error: ' + Array.prototype.join.call(arguments, ' '));
    consoleError.apply(console, arguments);
  };

  var D = JSON.parse(document.getElementById('preview-data').textContent);
  var EPS = D.epsilon, Q = D.quantum, OX = D.origin[0], OY = D.origin[1];
  var ROLE = ['outer', 'hole', 'open'];
  var COLOUR = {outer: '#29b6f6', hole: '#ffa726', open: '#ec40fb', fill: 'rgba(41,182,246,0.13)',
                gap: '#ff1744', closed: '#00e676', spike: '#ffea00', worst: '#ff5252', cell: 'rgba(255,255,255,0.12)'};
  var N = D.layers.length;
  var cache = {};

  // control points of layer k's contours, mm: [{role, closed, xy: Float64Array(2 (1 + 3 m))}]
  function contours(k) {
    if (cache[k]) return cache[k];
    var out = [];
    var cs = D.layers[k].c;
    for (var i = 0; i < cs.length; i++) {
      var q = cs[i][2], xy = new Float64Array(q.length), ax = 0, ay = 0;
      for (var j = 0; j < q.length; j += 2) {
        ax += q[j]; ay += q[j + 1];
        xy[j] = OX + ax * Q; xy[j + 1] = OY + ay * Q;
      }
      out.push({role: ROLE[cs[i][0]], closed: cs[i][1] === 1, xy: xy});
    }
    cache[k] = out;
    return out;
  }

  // ---------------------------------------------------------------- state and layout
  var plan = document.getElementById('plan');
  var ctx = plan.getContext('2d');
  var slider = document.getElementById('slider');
  slider.max = String(Math.max(0, N - 1));
  var view = {layer: 0, cx: 0, cy: 0, scale: 1, yaw: -0.6, pitch: 0.9, zoom3d: 1};
  var W = 0, H = 0, fixed = {w: 0, h: 0};  // fixed: a canvas size the URL asks for (#w=&h=)

  function resize() {
    var r = plan.parentElement.getBoundingClientRect();
    var dpr = window.devicePixelRatio || 1;
    W = Math.max(50, Math.floor(fixed.w || r.width)); H = Math.max(50, Math.floor(fixed.h || r.height));
    plan.width = Math.round(W * dpr); plan.height = Math.round(H * dpr);
    plan.style.width = W + 'px'; plan.style.height = H + 'px';
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
  }
  function fit() {
    var b = D.bbox;
    view.cx = (b[0][0] + b[1][0]) / 2; view.cy = (b[0][1] + b[1][1]) / 2;
    var span = Math.max(b[1][0] - b[0][0], b[1][1] - b[0][1], EPS);
    view.scale = 0.9 * Math.min(W, H) / span;
  }
  function maxScale() { return Math.min(W, H) / EPS; } // one eps cell fills the view
  function minScale() { var b = D.bbox; return 0.2 * Math.min(W, H) / Math.max(b[1][0] - b[0][0], b[1][1] - b[0][1], EPS); }
  function clampScale() { view.scale = Math.min(maxScale(), Math.max(minScale(), view.scale)); }
  function sx(x) { return (x - view.cx) * view.scale + W / 2; }
  function sy(y) { return H / 2 - (y - view.cy) * view.scale; }
  function mmX(px) { return (px - W / 2) / view.scale + view.cx; }
  function mmY(py) { return (H / 2 - py) / view.scale + view.cy; }

  // ---------------------------------------------------------------- the layer
  function tracePath(c) {
    var p = c.xy;
    ctx.moveTo(sx(p[0]), sy(p[1]));
    for (var j = 2; j + 5 < p.length; j += 6) {
      ctx.bezierCurveTo(sx(p[j]), sy(p[j + 1]), sx(p[j + 2]), sy(p[j + 3]), sx(p[j + 4]), sy(p[j + 5]));
    }
    if (c.closed) ctx.closePath();
  }
  function num(v) { return String(parseFloat(v.toPrecision(3))); }
  function niceLength(target) {
    var e = Math.pow(10, Math.floor(Math.log10(target))), steps = [1, 2, 5, 10];
    for (var i = 0; i < steps.length; i++) if (steps[i] * e >= target) return steps[i] * e;
    return 10 * e;
  }
  function drawCells() {
    var cellPx = EPS * view.scale;
    if (cellPx < 6) return;
    ctx.strokeStyle = COLOUR.cell; ctx.lineWidth = 1;
    ctx.beginPath();
    var i0 = Math.floor((mmX(0) - OX) / EPS), i1 = Math.ceil((mmX(W) - OX) / EPS);
    for (var i = i0; i <= i1; i++) { var x = Math.round(sx(OX + i * EPS)) + 0.5; ctx.moveTo(x, 0); ctx.lineTo(x, H); }
    var j0 = Math.floor((mmY(H) - OY) / EPS), j1 = Math.ceil((mmY(0) - OY) / EPS);
    for (var j = j0; j <= j1; j++) { var y = Math.round(sy(OY + j * EPS)) + 0.5; ctx.moveTo(0, y); ctx.lineTo(W, y); }
    ctx.stroke();
  }
  function marker(x, y, width, colour, label, shape) {
    var px = sx(x), py = sy(y), r = Math.max(6, 0.5 * width * view.scale);
    ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = 2;
    ctx.beginPath();
    if (shape === 'cross') {
      ctx.moveTo(px - r, py - r); ctx.lineTo(px + r, py + r); ctx.moveTo(px - r, py + r); ctx.lineTo(px + r, py - r);
    } else if (shape === 'square') {
      ctx.rect(px - r, py - r, 2 * r, 2 * r);
    } else {
      ctx.arc(px, py, r, 0, 2 * Math.PI);
    }
    ctx.stroke();
    ctx.font = '12px sans-serif';
    ctx.fillText(label, px + r + 3, py - 3);
  }
  function fmt(v, d) { return (v === null || v === undefined) ? '-' : Number(v).toFixed(d === undefined ? 3 : d); }
  function draw2d() {
    ctx.fillStyle = '#15171a'; ctx.fillRect(0, 0, W, H);
    drawCells();
    var cs = contours(view.layer), i;
    ctx.beginPath();
    for (i = 0; i < cs.length; i++) if (cs[i].closed) tracePath(cs[i]);
    ctx.fillStyle = COLOUR.fill; ctx.fill('evenodd');
    ctx.lineWidth = 2; ctx.lineJoin = 'round';
    for (i = 0; i < cs.length; i++) {
      ctx.beginPath(); tracePath(cs[i]);
      ctx.strokeStyle = COLOUR[cs[i].role];
      ctx.setLineDash(cs[i].role === 'open' ? [6, 3] : []);
      ctx.stroke();
    }
    ctx.setLineDash([]);
    var L = D.layers[view.layer];
    (L.gaps || []).forEach(function (g) { marker(g[0], g[1], g[2], COLOUR.gap, 'gap ' + fmt(g[2]) + ' mm', 'circle'); });
    (L.closed_gaps || []).forEach(function (g) { marker(g[0], g[1], g[2], COLOUR.closed, 'closed gap ' + fmt(g[2]) + ' mm', 'circle'); });
    (L.spikes || []).forEach(function (s) { marker(s[0], s[1], 0, COLOUR.spike, 'spike cut, ' + fmt(s[2]) + ' mm long, ' + fmt(s[3], 4) + ' mm wide', 'square'); });
    if (L.acc && L.acc.at) marker(L.acc.at[0], L.acc.at[1], 0, COLOUR.worst, 'worst ' + fmt(L.acc.worst, 4) + ' mm', 'cross');
    // scale bar
    var len = niceLength(120 / view.scale), px = len * view.scale;
    ctx.fillStyle = '#eeeeee'; ctx.fillRect(16, H - 24, px, 4);
    ctx.font = '12px sans-serif';
    var cells = len / EPS;
    ctx.fillText(num(len) + ' mm' + (cells <= 1000 ? ' (' + num(cells) + ' cells)' : ''), 16, H - 30);
  }

  // ---------------------------------------------------------------- the panel
  function info() {
    var L = D.layers[view.layer], cs = contours(view.layer);
    var n = {outer: 0, hole: 0, open: 0};
    cs.forEach(function (c) { n[c.role] += 1; });
    var rows = [
      ['layer', view.layer + ' of ' + (N - 1) + (L.i !== view.layer ? ' (index ' + L.i + ')' : '')],
      ['z', fmt(L.z, 4) + ' mm'], ['thickness', fmt(L.h, 4) + ' mm'],
      ['contours', cs.length + ': ' + n.outer + ' outer, ' + n.hole + ' holes, ' + n.open + ' open'],
      ['gaps', String((L.gaps || []).length)], ['closed gaps', String((L.closed_gaps || []).length || L.nc || 0)],
      ['spikes cut', String((L.spikes || []).length || L.ns || 0)], ['dropped inside', String(L.dropped || 0)],
    ];
    if (L.acc) {
      if (L.acc.curve !== undefined) rows.push(['curve distance', fmt(L.acc.curve, 4) + ' mm (' + fmt(L.acc.curve / EPS, 2) + ' eps)']);
      if (L.acc.region !== undefined) rows.push(['region distance', fmt(L.acc.region, 4) + ' mm (' + fmt(L.acc.region / EPS, 2) + ' eps)']);
      if (L.acc.paper !== undefined) rows.push(['to surfaces (max)', fmt(L.acc.paper, 4) + ' mm (' + fmt(L.acc.paper / EPS, 2) + ' eps)']);
    } else if (D.accuracy && !D.accuracy.ignored) {
      rows.push(['accuracy', 'layer not checked']);
    }
    rows.push(['view', fmt(view.scale * EPS, 2) + ' px per cell']);
    var html = '<table>' + rows.map(function (r) { return '<tr><th>' + r[0] + '</th><td>' + r[1] + '</td></tr>'; }).join('') + '</table>';
    var sites = [];
    (L.gaps || []).forEach(function (g) { sites.push([g[0], g[1], 'gap ' + fmt(g[2]) + ' mm', 'gap']); });
    (L.closed_gaps || []).forEach(function (g) { sites.push([g[0], g[1], 'closed gap ' + fmt(g[2]) + ' mm', 'closed']); });
    (L.spikes || []).forEach(function (s) { sites.push([s[0], s[1], 'spike ' + fmt(s[2]) + ' mm', 'spike']); });
    if (L.acc && L.acc.at) sites.push([L.acc.at[0], L.acc.at[1], 'worst error ' + fmt(L.acc.worst, 4) + ' mm', 'worst']);
    if (sites.length) {
      html += '<div class="sites">' + sites.map(function (s, k) {
        return '<a href="#" data-k="' + k + '" style="color:' + COLOUR[s[3]] + '">' + s[2] + ' at (' + fmt(s[0], 2) + ', ' + fmt(s[1], 2) + ')</a>';
      }).join('<br>') + '</div>';
    }
    var box = document.getElementById('info');
    box.innerHTML = html;
    Array.prototype.forEach.call(box.querySelectorAll('.sites a'), function (a) {
      a.addEventListener('click', function (e) {
        e.preventDefault();
        var s = sites[Number(a.getAttribute('data-k'))];
        view.cx = s[0]; view.cy = s[1]; view.scale = 16 / EPS; clampScale(); render();
      });
    });
    slider.value = String(view.layer);
  }

  // ---------------------------------------------------------------- 3-D stack (WebGL)
  var gl = null, prog = null, ranges = [], nVerts = 0, uMat, uCol;
  var stack = document.getElementById('stack');
  function stackVertices() {
    // each contour as a polyline through its segments' ends and middles, at the layer's z
    var b = D.bbox, mx = (b[0][0] + b[1][0]) / 2, my = (b[0][1] + b[1][1]) / 2, mz = (b[0][2] + b[1][2]) / 2;
    var chunks = [], total = 0;
    for (var k = 0; k < N; k++) {
      var start = total, cs = contours(k), z = D.layers[k].z - mz;
      for (var i = 0; i < cs.length; i++) {
        var p = cs[i].xy, m = (p.length - 2) / 6, v = new Float32Array(m * 2 * 2 * 3), o = 0;
        for (var s = 0; s < m; s++) {
          var a = 6 * s;
          var hx = (p[a] + 3 * p[a + 2] + 3 * p[a + 4] + p[a + 6]) / 8, hy = (p[a + 1] + 3 * p[a + 3] + 3 * p[a + 5] + p[a + 7]) / 8;
          v.set([p[a] - mx, p[a + 1] - my, z, hx - mx, hy - my, z, hx - mx, hy - my, z, p[a + 6] - mx, p[a + 7] - my, z], o);
          o += 12;
        }
        chunks.push(v); total += v.length / 3;
      }
      ranges.push([start, total - start]);
    }
    var all = new Float32Array(total * 3), off = 0;
    chunks.forEach(function (c) { all.set(c, off); off += c.length; });
    nVerts = total;
    return all;
  }
  function initGL() {
    try {
      gl = stack.getContext('webgl', {antialias: true, preserveDrawingBuffer: true});
    } catch (e) { gl = null; }
    if (!gl) {
      document.getElementById('stack-note').textContent = 'WebGL is not available here: no 3-D view.';
      return;
    }
    function shader(type, src) {
      var s = gl.createShader(type);
      gl.shaderSource(s, src); gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error('shader: ' + gl.getShaderInfoLog(s));
      return s;
    }
    prog = gl.createProgram();
    gl.attachShader(prog, shader(gl.VERTEX_SHADER,
      'attribute vec3 p; uniform mat4 m; void main() { gl_Position = m * vec4(p, 1.0); }'));
    gl.attachShader(prog, shader(gl.FRAGMENT_SHADER,
      'precision mediump float; uniform vec4 c; void main() { gl_FragColor = c; }'));
    gl.linkProgram(prog);
    if (!gl.getProgramParameter(prog, gl.LINK_STATUS)) throw new Error('link: ' + gl.getProgramInfoLog(prog));
    gl.useProgram(prog);
    var buf = gl.createBuffer();
    gl.bindBuffer(gl.ARRAY_BUFFER, buf);
    gl.bufferData(gl.ARRAY_BUFFER, stackVertices(), gl.STATIC_DRAW);
    var loc = gl.getAttribLocation(prog, 'p');
    gl.enableVertexAttribArray(loc);
    gl.vertexAttribPointer(loc, 3, gl.FLOAT, false, 0, 0);
    uMat = gl.getUniformLocation(prog, 'm'); uCol = gl.getUniformLocation(prog, 'c');
    gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
  }
  function matrix() {
    // orthographic: rotate about z by yaw, tilt about x by pitch, fit the box's diagonal
    var b = D.bbox, d = Math.hypot(b[1][0] - b[0][0], b[1][1] - b[0][1], b[1][2] - b[0][2]) || 1;
    var s = 1.9 / d * view.zoom3d, cy = Math.cos(view.yaw), sy_ = Math.sin(view.yaw), cp = Math.cos(view.pitch), sp = Math.sin(view.pitch);
    var a = stack.width / stack.height, sxs = s / Math.max(a, 1), sys = s * Math.min(a, 1);
    // x' = rotated x; screen y = the rotated y tilted by pitch (0: seen from above) plus z; depth the rest
    var r = [[cy, -sy_, 0], [cp * sy_, cp * cy, sp], [sp * sy_, sp * cy, -cp]], dz = 1.0 / d;
    // column-major mat4
    return new Float32Array([
      sxs * r[0][0], sys * r[1][0], -dz * r[2][0], 0,
      sxs * r[0][1], sys * r[1][1], -dz * r[2][1], 0,
      sxs * r[0][2], sys * r[1][2], -dz * r[2][2], 0,
      0, 0, 0, 1]);
  }
  function draw3d() {
    if (!gl) return;
    gl.viewport(0, 0, stack.width, stack.height);
    gl.clearColor(0.08, 0.09, 0.1, 1); gl.clear(gl.COLOR_BUFFER_BIT);
    gl.uniformMatrix4fv(uMat, false, matrix());
    var every = Math.max(1, Math.floor(N / 400));
    gl.uniform4f(uCol, 0.6, 0.7, 0.8, 0.35);
    for (var k = 0; k < N; k += every) if (ranges[k][1]) gl.drawArrays(gl.LINES, ranges[k][0], ranges[k][1]);
    var cur = ranges[view.layer];
    gl.uniform4f(uCol, 1.0, 0.25, 0.2, 1.0);
    if (cur[1]) {
      for (var t = 0; t < 3; t++) gl.drawArrays(gl.LINES, cur[0], cur[1]);
    }
  }

  // ---------------------------------------------------------------- render, input
  function writeState(extra) {
    var r = plan.getBoundingClientRect(), r3 = stack.getBoundingClientRect();
    var st = {layer: view.layer, cx: view.cx, cy: view.cy, scale: view.scale, yaw: view.yaw, pitch: view.pitch,
              canvas: {left: r.left + window.scrollX, top: r.top + window.scrollY, width: W, height: H},
              stack: {left: r3.left + window.scrollX, top: r3.top + window.scrollY, width: r3.width, height: r3.height},
              webgl: !!gl, layers: N, errors: nErrors};
    if (extra) for (var key in extra) st[key] = extra[key];
    var box = document.getElementById('state');
    var old = box.textContent ? JSON.parse(box.textContent) : {};
    if (old.ready_ms !== undefined && st.ready_ms === undefined) st.ready_ms = old.ready_ms;
    box.textContent = JSON.stringify(st);
  }
  function render() {
    draw2d(); info(); draw3d(); writeState();
  }
  function setLayer(k) {
    view.layer = Math.max(0, Math.min(N - 1, k | 0));
    render();
  }
  slider.addEventListener('input', function () { setLayer(Number(slider.value)); });
  function onKey(e) {
    var k = e.key;
    var step = {ArrowRight: 1, ArrowUp: 1, ArrowLeft: -1, ArrowDown: -1, PageUp: 10, PageDown: -10};
    if (k in step) setLayer(view.layer + step[k]);
    else if (k === 'Home') setLayer(0);
    else if (k === 'End') setLayer(N - 1);
    else if (k === '+' || k === '=') { view.scale *= 1.5; clampScale(); render(); }
    else if (k === '-') { view.scale /= 1.5; clampScale(); render(); }
    else if (k === 'f') { fit(); render(); }
    else return;
    e.preventDefault();
  }
  window.addEventListener('keydown', onKey, true);
  plan.addEventListener('wheel', function (e) {
    e.preventDefault();
    var r = plan.getBoundingClientRect(), px = e.clientX - r.left, py = e.clientY - r.top;
    var x = mmX(px), y = mmY(py);
    view.scale *= Math.pow(1.2, -e.deltaY / 100); clampScale();
    view.cx = x - (px - W / 2) / view.scale; view.cy = y + (py - H / 2) / view.scale;
    render();
  }, {passive: false});
  function dragger(el, move) {
    var last = null;
    el.addEventListener('mousedown', function (e) { last = [e.clientX, e.clientY]; e.preventDefault(); });
    window.addEventListener('mousemove', function (e) {
      if (!last) return;
      move(e.clientX - last[0], e.clientY - last[1]); last = [e.clientX, e.clientY];
    });
    window.addEventListener('mouseup', function () { last = null; });
  }
  dragger(plan, function (dx, dy) { view.cx -= dx / view.scale; view.cy += dy / view.scale; render(); });
  dragger(stack, function (dx, dy) {
    view.yaw += dx * 0.01; view.pitch = Math.max(0, Math.min(Math.PI, view.pitch + dy * 0.01)); draw3d(); writeState();
  });
  stack.addEventListener('wheel', function (e) {
    e.preventDefault(); view.zoom3d *= Math.pow(1.2, -e.deltaY / 100); draw3d();
  }, {passive: false});
  document.getElementById('fit').addEventListener('click', function () { fit(); render(); });
  document.getElementById('cell').addEventListener('click', function () { view.scale = 40 / EPS; clampScale(); render(); });
  window.addEventListener('resize', function () { resize(); clampScale(); render(); });

  function applyHash() {
    var h = {}, parts = window.location.hash.replace(/^#/, '').split('&');
    parts.forEach(function (p) { var kv = p.split('='); if (kv[0]) h[decodeURIComponent(kv[0])] = decodeURIComponent(kv[1] || ''); });
    if (h.w !== undefined || h.h !== undefined) {
      fixed.w = parseInt(h.w, 10) || 0; fixed.h = parseInt(h.h, 10) || 0; resize();
      if (h.scale === undefined) fit();
    }
    if (h.layer !== undefined) view.layer = Math.max(0, Math.min(N - 1, parseInt(h.layer, 10) || 0));
    if (h.scale !== undefined) view.scale = parseFloat(h.scale);
    if (h.cx !== undefined) view.cx = parseFloat(h.cx);
    if (h.cy !== undefined) view.cy = parseFloat(h.cy);
    if (h.yaw !== undefined) view.yaw = parseFloat(h.yaw);
    if (h.pitch !== undefined) view.pitch = parseFloat(h.pitch);
    if (h.scale === undefined) clampScale();
    render();
    if (h.press) {
      h.press.split(',').forEach(function (key) {
        window.dispatchEvent(new KeyboardEvent('keydown', {key: key, bubbles: true, cancelable: true}));
      });
    }
  }
  window.addEventListener('hashchange', applyHash);

  document.getElementById('title').textContent = D.source + ': ' + N + ' layers, layer height ' + D.layer_height +
    ' mm, eps ' + EPS + ' mm' + (D.accuracy ? (D.accuracy.ignored ? '; ' + D.accuracy.ignored : '; accuracy from ' + D.accuracy.file) : '');
  resize(); fit();
  initGL();
  applyHash();
  writeState({ready_ms: Math.round(performance.now())});
  document.body.setAttribute('data-ready', '1');
})();
