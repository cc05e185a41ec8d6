// viewer's browser page (viewer/surfaces/webpage.py inlines this file). It draws with the
// programs Python expanded from shaders/ for GLSL ES 3.00 and the uniform values Python
// computed; here are only the camera's matrices (rendering/matrices.py's formulas, float64),
// the cells' centres and normals for flat's geometry-free route, and the input.
// Contract: the picture is the first <canvas>; documentElement.dataset.viewer is "still"
// once the full-detail frame is drawn, "loading" or "moving" before.
"use strict";
(async function () {
  const root = document.documentElement;
  root.dataset.viewer = "loading";
  const meta = JSON.parse(document.getElementById("viewer-meta").textContent);
  const canvas = document.getElementById("view");
  const status = document.getElementById("status");
  const say = (t) => { status.textContent = t; };

  // base64 decoded by the browser (a data: URL, nothing fetched), inflated by its
  // DecompressionStream: the proxies' blob first (the first picture), then the rest.
  async function inflate(id) {
    const b64 = document.getElementById(id).textContent.trim();
    const raw = await (await fetch(`data:application/octet-stream;base64,${b64}`)).blob();
    const stream = raw.stream().pipeThrough(new DecompressionStream("deflate"));
    return await new Response(stream).arrayBuffer();
  }
  const buffers = [null, null];
  const view = (d) => {
    const T = { float32: Float32Array, uint32: Uint32Array, uint8: Uint8Array }[d.type];
    return new T(buffers[d.blob], d.offset, d.length / T.BYTES_PER_ELEMENT);
  };
  const times = { first: null, still: null, frames: 0 };
  window.viewerPage = { times };

  const gl = canvas.getContext("webgl2", {
    antialias: false, preserveDrawingBuffer: true, alpha: true, depth: true,
  });
  if (!gl) { say("this browser has no WebGL2"); root.dataset.viewer = "failed"; return; }
  const W = meta.width, H = meta.height;

  // MSAA as the PNG's: a multisampled renderbuffer of the scene's sample count, resolved
  // by a blit (the context's own antialias flag would let the browser pick the count).
  let msaa = null;
  if (meta.samples > 1) {
    const n = Math.min(meta.samples, gl.getParameter(gl.MAX_SAMPLES));
    const fb = gl.createFramebuffer();
    gl.bindFramebuffer(gl.FRAMEBUFFER, fb);
    const color = gl.createRenderbuffer();
    gl.bindRenderbuffer(gl.RENDERBUFFER, color);
    gl.renderbufferStorageMultisample(gl.RENDERBUFFER, n, gl.RGBA8, W, H);
    gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.COLOR_ATTACHMENT0, gl.RENDERBUFFER, color);
    const depth = gl.createRenderbuffer();
    gl.bindRenderbuffer(gl.RENDERBUFFER, depth);
    gl.renderbufferStorageMultisample(gl.RENDERBUFFER, n, gl.DEPTH_COMPONENT24, W, H);
    gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, depth);
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    msaa = { fb, samples: n };
  }

  // Geometry: each level's indexed buffers (Gouraud, Phong) and, made when flat first
  // draws it, flat's unshared corners.
  const upload = (target, data) => {
    const b = gl.createBuffer();
    gl.bindBuffer(target, b);
    gl.bufferData(target, data, gl.STATIC_DRAW);
    return b;
  };
  function level(d) {
    const pos = view(d.a_pos), cells = view(d.cells);
    const out = { d, parts: d.parts, indexed: { a_pos: [upload(gl.ARRAY_BUFFER, pos), 3] } };
    out.indexed.a_normal = [upload(gl.ARRAY_BUFFER, view(d.a_normal)), 3];
    if (d.a_color) out.indexed.a_color = [upload(gl.ARRAY_BUFFER, view(d.a_color)), 3];
    if (d.a_uv) out.indexed.a_uv = [upload(gl.ARRAY_BUFFER, view(d.a_uv)), 2];
    if (d.a_field) out.indexed.a_field = [upload(gl.ARRAY_BUFFER, view(d.a_field)), 1];
    out.index = upload(gl.ELEMENT_ARRAY_BUFFER, cells);
    return out;
  }
  // Flat: each corner carries its cell's centre, normal, mean colour, mean scalar and mean
  // UV (float64 sums of the float32 nodes, as flat.geom's, rounded once).
  function flatBuffers(lv) {
    if (lv.flat) return lv.flat;
    const pos = view(lv.d.a_pos), cells = view(lv.d.cells);
    const color = lv.d.a_color ? view(lv.d.a_color) : null;
    const uv = lv.d.a_uv ? view(lv.d.a_uv) : null;
    const field = lv.d.a_field ? view(lv.d.a_field) : null;
    const nc = cells.length / 3, P = new Float32Array(nc * 9), C = new Float32Array(nc * 9);
    const N = new Float32Array(nc * 9);
    const K = color ? new Float32Array(nc * 9) : null, U = uv ? new Float32Array(nc * 6) : null;
    const S = field ? new Float32Array(nc * 3) : null;
    for (let c = 0; c < nc; c++) {
      const i0 = cells[3 * c], i1 = cells[3 * c + 1], i2 = cells[3 * c + 2];
      const x0 = pos[3 * i0], y0 = pos[3 * i0 + 1], z0 = pos[3 * i0 + 2];
      const x1 = pos[3 * i1], y1 = pos[3 * i1 + 1], z1 = pos[3 * i1 + 2];
      const x2 = pos[3 * i2], y2 = pos[3 * i2 + 1], z2 = pos[3 * i2 + 2];
      const ax = x1 - x0, ay = y1 - y0, az = z1 - z0, bx = x2 - x0, by = y2 - y0, bz = z2 - z0;
      let nx = ay * bz - az * by, ny = az * bx - ax * bz, nz = ax * by - ay * bx;
      const len = Math.hypot(nx, ny, nz);
      if (len > 0) { nx /= len; ny /= len; nz /= len; } else { nx = 0; ny = 0; nz = 1; }
      const cx = (x0 + x1 + x2) / 3, cy = (y0 + y1 + y2) / 3, cz = (z0 + z1 + z2) / 3;
      const corners = [i0, i1, i2];
      for (let k = 0; k < 3; k++) {
        const o = 9 * c + 3 * k, i = corners[k];
        P[o] = pos[3 * i]; P[o + 1] = pos[3 * i + 1]; P[o + 2] = pos[3 * i + 2];
        C[o] = cx; C[o + 1] = cy; C[o + 2] = cz;
        N[o] = nx; N[o + 1] = ny; N[o + 2] = nz;
        if (K) {
          for (let j = 0; j < 3; j++) {
            K[o + j] = (color[3 * i0 + j] + color[3 * i1 + j] + color[3 * i2 + j]) / 3;
          }
        }
        if (S) S[3 * c + k] = (field[i0] + field[i1] + field[i2]) / 3;
        if (U) {
          for (let j = 0; j < 2; j++) {
            U[6 * c + 2 * k + j] = (uv[2 * i0 + j] + uv[2 * i1 + j] + uv[2 * i2 + j]) / 3;
          }
        }
      }
    }
    lv.flat = {
      a_pos: [upload(gl.ARRAY_BUFFER, P), 3],
      a_centre: [upload(gl.ARRAY_BUFFER, C), 3],
      a_cell_normal: [upload(gl.ARRAY_BUFFER, N), 3],
    };
    if (K) lv.flat.a_color = [upload(gl.ARRAY_BUFFER, K), 3];
    if (U) lv.flat.a_uv = [upload(gl.ARRAY_BUFFER, U), 2];
    if (S) lv.flat.a_field = [upload(gl.ARRAY_BUFFER, S), 1];
    return lv.flat;
  }
  // The wireframe's edges, each once (overlays.py's): made when W first draws this level.
  function edges(lv) {
    if (lv.edges) return lv.edges;
    const cells = view(lv.d.cells), n = view(lv.d.a_pos).length / 3;
    const keys = new Float64Array(cells.length);  // a * n + b, a < b: exact below 2^53
    for (let c = 0; c < cells.length; c += 3) {
      for (let k = 0; k < 3; k++) {
        const a = cells[c + k], b = cells[c + (k + 1) % 3];
        keys[c + k] = a < b ? a * n + b : b * n + a;
      }
    }
    keys.sort();
    const out = new Uint32Array(2 * keys.length);
    let m = 0;
    for (let i = 0; i < keys.length; i++) {
      if (i > 0 && keys[i] === keys[i - 1]) continue;
      const a = Math.floor(keys[i] / n);
      out[m++] = a;
      out[m++] = keys[i] - a * n;
    }
    lv.edges = { index: upload(gl.ELEMENT_ARRAY_BUFFER, out.subarray(0, m)), count: m };
    return lv.edges;
  }
  // A colour map's table (field.glsl): K x 1 float32 RGB texels, linear (nearest for bands),
  // clamped at the ends, as gpumeshes.py's. Linear filtering of float32 texels needs
  // OES_texture_float_linear; without it the table is half floats (filterable in WebGL2).
  const floatLinear = gl.getExtension("OES_texture_float_linear") !== null;
  function cmapTexture(t) {
    const tex = gl.createTexture();
    gl.bindTexture(gl.TEXTURE_2D, tex);
    gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
    const format = t.nearest || floatLinear ? gl.RGB32F : gl.RGB16F;
    gl.texImage2D(gl.TEXTURE_2D, 0, format, t.width, 1, 0, gl.RGB, gl.FLOAT, view(t));
    const f = t.nearest ? gl.NEAREST : gl.LINEAR;
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, f);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, f);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
    gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
    return tex;
  }
  function textures(m) {
    const out = {};
    for (const [name, t] of Object.entries(m.textures)) {
      if (t.cmap) { out[name] = cmapTexture(t); continue; }
      const tex = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_2D, tex);
      gl.pixelStorei(gl.UNPACK_ALIGNMENT, 1);
      gl.texImage2D(gl.TEXTURE_2D, 0, t.srgb ? gl.SRGB8_ALPHA8 : gl.RGBA8, t.width, t.height,
        0, gl.RGBA, gl.UNSIGNED_BYTE, view(t));
      const f = meta.nearest ? gl.NEAREST : gl.LINEAR;
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, f);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MAG_FILTER, f);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.REPEAT);
      gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.REPEAT);
      out[name] = tex;
    }
    return out;
  }

  // Programs, compiled at first use.
  const programs = [];
  function program(i) {
    if (programs[i]) return programs[i];
    const src = i === "lines" ? meta.lines : typeof i === "string" ? meta.peel[i]
      : meta.programs[i];
    const p = gl.createProgram();
    for (const [type, text] of [[gl.VERTEX_SHADER, src.vertex], [gl.FRAGMENT_SHADER, src.fragment]]) {
      const s = gl.createShader(type);
      gl.shaderSource(s, text);
      gl.compileShader(s);
      if (!gl.getShaderParameter(s, gl.COMPILE_STATUS)) throw new Error(gl.getShaderInfoLog(s));
      gl.attachShader(p, s);
    }
    gl.linkProgram(p);
    if (!gl.getProgramParameter(p, gl.LINK_STATUS)) throw new Error(gl.getProgramInfoLog(p));
    const uniforms = [];
    for (let k = 0; k < gl.getProgramParameter(p, gl.ACTIVE_UNIFORMS); k++) {
      const u = gl.getActiveUniform(p, k);
      uniforms.push({ name: u.name.replace(/\[0\]$/, ""), type: u.type,
        loc: gl.getUniformLocation(p, u.name) });
    }
    programs[i] = { p, uniforms, vaos: new Map() };
    return programs[i];
  }
  let vaoIds = 0;
  function vao(prog, lv, flat, wire = false) {
    if (lv.id === undefined) lv.id = vaoIds++;
    const key = lv.id + (wire ? ":wire" : flat ? ":flat" : ":indexed");
    let v = prog.vaos.get(key);
    if (v) return v;
    const attrs = flat && !wire ? flatBuffers(lv) : lv.indexed;
    v = gl.createVertexArray();
    gl.bindVertexArray(v);
    for (const [name, [buf, size]] of Object.entries(attrs)) {
      const loc = gl.getAttribLocation(prog.p, name);
      if (loc < 0) continue;
      gl.bindBuffer(gl.ARRAY_BUFFER, buf);
      gl.enableVertexAttribArray(loc);
      gl.vertexAttribPointer(loc, size, gl.FLOAT, false, 0, 0);
    }
    if (wire) gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, edges(lv).index);
    else if (!flat) gl.bindBuffer(gl.ELEMENT_ARRAY_BUFFER, lv.index);
    gl.bindVertexArray(null);
    prog.vaos.set(key, v);
    return v;
  }

  // The camera: matrices.py's look_at, perspective and orthographic, in float64.
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const mul = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
    a[0] * b[1] - a[1] * b[0]];
  const unit = (a) => mul(a, 1 / Math.sqrt(dot(a, a)));
  function lookAt(eye, target, up) {
    const f = unit(sub(target, eye));
    let u = sub(up, mul(f, dot(up, f)));
    u = mul(u, 1 / Math.sqrt(dot(u, u)));
    const r = cross(f, u), b = [-f[0], -f[1], -f[2]];
    const rows = [r, u, b];
    const m = [[...r, 0], [...u, 0], [...b, 0], [0, 0, 0, 1]];
    for (let i = 0; i < 3; i++) m[i][3] = -dot(rows[i], eye);
    return m;
  }
  function projection(c) {
    const a = W / H, m = [[0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]];
    if (c.projection === "orthographic") {
      m[0][0] = 2 / (c.height * a); m[1][1] = 2 / c.height;
      m[2][2] = -2 / (c.far - c.near); m[2][3] = -(c.far + c.near) / (c.far - c.near);
      m[3][3] = 1;
    } else {
      const t = 1 / Math.tan((c.fov * Math.PI / 180) / 2);
      m[0][0] = t / a; m[1][1] = t;
      m[2][2] = (c.far + c.near) / (c.near - c.far);
      m[2][3] = 2 * c.far * c.near / (c.near - c.far);
      m[3][2] = -1;
    }
    return m;
  }
  function mvp(c) {
    const o = meta.origin;
    const v = lookAt(sub(c.eye, o), sub(c.target, o), c.up), p = projection(c);
    const out = new Float32Array(16);  // column-major
    for (let i = 0; i < 4; i++) {
      for (let j = 0; j < 4; j++) {
        let s = 0;
        for (let k = 0; k < 4; k++) s += p[i][k] * v[k][j];
        out[4 * j + i] = s;
      }
    }
    return out;
  }
  // Near and far after a move: camera.py's sphere bracket, 0.99 (d - r) and 1.01 (d + r).
  function refit(c) {
    const f = unit(sub(c.target, c.eye)), d = dot(sub(meta.centre, c.eye), f);
    const r = meta.radius;
    c.far = 1.01 * (d + r);
    c.near = Math.max(0.99 * (d - r), c.far * 1e-4);
  }

  const state = {
    shading: meta.shading,
    terms: [true, true, true, true],
    wire: meta.wireframe,
    cull: meta.cull_back,
    light: -1,  // -1: all of the scene's lights; i: light i alone (L)
    headlight: false,  // Shift+L: a directional light along the view direction, last
    camera: JSON.parse(JSON.stringify(meta.camera)),
  };

  // meshes[i]: { textures, levels: [proxy, full] or [full] } as their blobs arrive
  const meshes = meta.meshes.map(() => ({ textures: {}, levels: [] }));
  // Moving frames may be drawn at 1/k of the size per axis, single-sampled: the canvas's
  // drawing buffer shrinks (its CSS size stays the scene's) and the browser scales it up
  // (the frame budget's second lever: a software WebGL's time goes with the pixels).
  function canvasSize(k) {
    const w = Math.ceil(W / k), h = Math.ceil(H / k);
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    return { fb: null, w, h };
  }
  function draw(proxy, k = 1) {
    const c = state.camera;
    const small = canvasSize(k);
    const t = k > 1 ? null : msaa ? { fb: msaa.fb, w: W, h: H } : null;
    const name = `${state.shading}:${state.terms.map((t) => (t ? "1" : "0")).join("")}:` +
      `${c.projection}:${state.light}:${state.headlight ? 1 : 0}`;
    const items = meta.variants[name];
    const peel = meta.peel && items.some((item) => item.transparent);
    const m4 = mvp(c);
    const eye = sub(c.eye, meta.origin), toViewer = unit(sub(c.eye, c.target));
    gl.bindFramebuffer(gl.FRAMEBUFFER, t ? t.fb : peel ? peelTargets().opaqueFb : null);
    gl.viewport(0, 0, small.w, small.h);
    const bg = meta.background;
    gl.clearColor(bg[0], bg[1], bg[2], 1);
    gl.clearDepth(1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    gl.enable(gl.DEPTH_TEST);
    gl.depthFunc(gl.LESS);
    gl.frontFace(gl.CCW);
    if (state.cull) { gl.enable(gl.CULL_FACE); gl.cullFace(gl.BACK); } else {
      gl.disable(gl.CULL_FACE);
    }
    const flat = state.shading === "flat";
    const own = { u_mvp: m4, u_eye: eye, u_to_viewer: toViewer };
    drawItems(peel ? items.filter((item) => !item.transparent) : items, own, {}, proxy, flat);
    if (state.wire) {  // the cells' edges, unlit, pulled towards the eye by the depth bias
      const prog = program("lines");
      gl.useProgram(prog.p);
      const own = { u_mvp: m4, ...meta.lines.values };
      for (const u of prog.uniforms) {
        const v = own[u.name];
        if (u.type === gl.FLOAT_MAT4) gl.uniformMatrix4fv(u.loc, false, v);
        else if (u.type === gl.FLOAT_VEC3) gl.uniform3fv(u.loc, new Float32Array(v));
        else gl.uniform1f(u.loc, v);
      }
      for (const mesh of meshes) {
        const lv = proxy ? mesh.levels[0] : mesh.levels[mesh.levels.length - 1];
        gl.bindVertexArray(vao(prog, lv, false, true));
        gl.drawElements(gl.LINES, edges(lv).count, gl.UNSIGNED_INT, 0);
      }
    }
    gl.bindVertexArray(null);
    times.frames++;
    if (peel) peelFrame(items.filter((item) => item.transparent), own, proxy, flat, t);
    else if (t) {  // the multisampled frame resolved to the canvas
      gl.bindFramebuffer(gl.READ_FRAMEBUFFER, t.fb);
      gl.bindFramebuffer(gl.DRAW_FRAMEBUFFER, null);
      gl.blitFramebuffer(0, 0, W, H, 0, 0, W, H, gl.COLOR_BUFFER_BIT, gl.NEAREST);
      gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    }
  }
  // Each item's program, uniforms (uniforms.py's values, the camera's `own`) and textures
  // (the mesh's, or `extra`'s by sampler name: the peel targets), then its cells.
  function drawItems(items, own, extra, proxy, flat) {
    for (const item of items) {
      const prog = program(item.program), mesh = meshes[item.mesh];
      const lv = proxy ? mesh.levels[0] : mesh.levels[mesh.levels.length - 1];
      const [start, count] = lv.parts[item.part];
      gl.useProgram(prog.p);
      const values = meta.values[item.values];
      let unitNo = 0;
      for (const u of prog.uniforms) {
        if (u.type === gl.SAMPLER_2D) {
          gl.activeTexture(gl.TEXTURE0 + unitNo);
          gl.bindTexture(gl.TEXTURE_2D, extra[u.name] || mesh.textures[item.textures[u.name]]);
          gl.uniform1i(u.loc, unitNo++);
          continue;
        }
        let v = u.name in own ? own[u.name] : values[u.name];
        if (u.name === "u_dir_L" && state.headlight) {  // the headlight's row: -forward
          v = [...v.slice(0, -3), ...own.u_to_viewer];
        }
        if (v === undefined) throw new Error(`no value for ${u.name}`);
        if (u.type === gl.FLOAT_MAT4) gl.uniformMatrix4fv(u.loc, false, v);
        else if (u.type === gl.FLOAT_VEC3) gl.uniform3fv(u.loc, new Float32Array(v));
        else if (u.type === gl.FLOAT) gl.uniform1f(u.loc, v);
        else if (u.type === gl.INT) gl.uniform1i(u.loc, v);
        else throw new Error(`uniform type of ${u.name}`);
      }
      gl.bindVertexArray(vao(prog, lv, flat));
      if (flat) gl.drawArrays(gl.TRIANGLES, 3 * start, 3 * count);
      else gl.drawElements(gl.TRIANGLES, 3 * count, gl.UNSIGNED_INT, 12 * start);
    }
    gl.bindVertexArray(null);
  }

  // Transparency: rendering/peeling.py's passes with its programs (shaders/peel.*). The
  // opaque frame (in `t`, the MSAA target, or the canvas) is resolved into an RGBA8 colour
  // and a depth texture; meta.peel.layers layers of the transparent items, nearest first,
  // at scale x scale samples a pixel into RGBA32F (the layer) and RG32F (its depth) targets,
  // each composited under those before (blend 1 - dst alpha, 1) in RGBA32F; then the final
  // pass over the opaque pixels into the canvas. WebGL2's occlusion queries answer a frame
  // later, so every layer is drawn (an empty one adds nothing: the same sum).
  let peelT = null;
  function peelTargets() {
    if (peelT) return peelT;
    for (const ext of ["EXT_color_buffer_float", "EXT_float_blend"]) {
      if (!gl.getExtension(ext)) throw new Error(`transparency needs WebGL2's ${ext}`);
    }
    const s = meta.peel.scale, fw = W * s, fh = H * s;
    const tex = (w, h, format) => {
      const x = gl.createTexture();
      gl.bindTexture(gl.TEXTURE_2D, x);
      gl.texStorage2D(gl.TEXTURE_2D, 1, format, w, h);
      for (const p of [gl.TEXTURE_MIN_FILTER, gl.TEXTURE_MAG_FILTER]) {
        gl.texParameteri(gl.TEXTURE_2D, p, gl.NEAREST);
      }
      return x;
    };
    const fbo = (colors, depth, rb = false) => {
      const f = gl.createFramebuffer();
      gl.bindFramebuffer(gl.FRAMEBUFFER, f);
      colors.forEach((c, i) => gl.framebufferTexture2D(gl.FRAMEBUFFER,
        gl.COLOR_ATTACHMENT0 + i, gl.TEXTURE_2D, c, 0));
      if (depth && rb) {
        gl.framebufferRenderbuffer(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.RENDERBUFFER, depth);
      } else if (depth) {
        gl.framebufferTexture2D(gl.FRAMEBUFFER, gl.DEPTH_ATTACHMENT, gl.TEXTURE_2D, depth, 0);
      }
      gl.drawBuffers(colors.map((_, i) => gl.COLOR_ATTACHMENT0 + i));
      if (gl.checkFramebufferStatus(gl.FRAMEBUFFER) !== gl.FRAMEBUFFER_COMPLETE) {
        throw new Error("transparency: the browser cannot draw into float targets");
      }
      return f;
    };
    const opaque = tex(W, H, gl.RGBA8), opaqueDepth = tex(W, H, gl.DEPTH_COMPONENT24);
    const layer = tex(fw, fh, gl.RGBA32F), z = [tex(fw, fh, gl.RG32F), tex(fw, fh, gl.RG32F)];
    const depth = gl.createRenderbuffer();
    gl.bindRenderbuffer(gl.RENDERBUFFER, depth);
    gl.renderbufferStorage(gl.RENDERBUFFER, gl.DEPTH_COMPONENT24, fw, fh);
    const accum = tex(fw, fh, gl.RGBA32F);
    peelT = {
      opaque, opaqueDepth, layer, z, accum, fw, fh,
      opaqueFb: fbo([opaque], opaqueDepth),
      layerFbs: [fbo([layer, z[0]], depth, true), fbo([layer, z[1]], depth, true)],
      accumFb: fbo([accum], null),
    };
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    return peelT;
  }
  function fullScreen(name, samplers, ints) {
    const prog = program(name);
    gl.useProgram(prog.p);
    let unitNo = 0;
    for (const u of prog.uniforms) {
      if (u.type === gl.SAMPLER_2D) {
        gl.activeTexture(gl.TEXTURE0 + unitNo);
        gl.bindTexture(gl.TEXTURE_2D, samplers[u.name]);
        gl.uniform1i(u.loc, unitNo++);
      } else gl.uniform1i(u.loc, ints[u.name]);
    }
    gl.drawArrays(gl.TRIANGLES, 0, 3);
  }
  function peelFrame(clear, own, proxy, flat, t) {
    const p = peelTargets(), zero = new Float32Array(4);
    if (t) {  // the multisampled opaque frame resolved, colour and depth (else drawn there)
      gl.bindFramebuffer(gl.READ_FRAMEBUFFER, t.fb);
      gl.bindFramebuffer(gl.DRAW_FRAMEBUFFER, p.opaqueFb);
      gl.blitFramebuffer(0, 0, W, H, 0, 0, W, H, gl.COLOR_BUFFER_BIT, gl.NEAREST);
      gl.blitFramebuffer(0, 0, W, H, 0, 0, W, H, gl.DEPTH_BUFFER_BIT, gl.NEAREST);
    }
    gl.bindFramebuffer(gl.READ_FRAMEBUFFER, p.opaqueFb);
    gl.bindFramebuffer(gl.DRAW_FRAMEBUFFER, null);  // the canvas: the opaque pixels
    gl.blitFramebuffer(0, 0, W, H, 0, 0, W, H, gl.COLOR_BUFFER_BIT, gl.NEAREST);
    gl.bindFramebuffer(gl.FRAMEBUFFER, p.accumFb);
    gl.clearBufferfv(gl.COLOR, 0, zero);
    for (let k = 0; k < meta.peel.layers; k++) {
      gl.bindFramebuffer(gl.FRAMEBUFFER, p.layerFbs[k % 2]);
      gl.viewport(0, 0, p.fw, p.fh);
      gl.clearBufferfv(gl.COLOR, 0, zero);
      gl.clearBufferfv(gl.COLOR, 1, zero);
      gl.clearBufferfv(gl.DEPTH, 0, new Float32Array([1]));
      gl.enable(gl.DEPTH_TEST);
      if (state.cull) gl.enable(gl.CULL_FACE);
      const extra = { u_peel_depth: p.z[(k + 1) % 2], u_opaque_depth: p.opaqueDepth };
      const layerOwn = { ...own, u_peel_layer: k, u_peel_scale: meta.peel.scale };
      drawItems(clear, layerOwn, extra, proxy, flat);
      gl.bindFramebuffer(gl.FRAMEBUFFER, p.accumFb);
      gl.disable(gl.DEPTH_TEST);
      gl.disable(gl.CULL_FACE);
      gl.enable(gl.BLEND);
      gl.blendEquation(gl.FUNC_ADD);
      gl.blendFunc(gl.ONE_MINUS_DST_ALPHA, gl.ONE);
      fullScreen("composite", { u_layer: p.layer }, {});
      gl.disable(gl.BLEND);
      gl.blendFunc(gl.ONE, gl.ZERO);
    }
    gl.bindFramebuffer(gl.FRAMEBUFFER, null);
    gl.viewport(0, 0, W, H);
    fullScreen("final", { u_opaque: p.opaque, u_layers: p.accum }, { u_scale: meta.peel.scale });
    gl.enable(gl.DEPTH_TEST);
  }

  // The camera as a scene snippet: `viewer shot` of it draws this still frame.
  const num = (x) => (Number.isInteger(x) ? x.toFixed(1) : String(x));
  const vec = (v) => `[${v.map(num).join(", ")}]`;
  // The lights in effect as the scene's [[light]] tables where L or Shift+L changed them
  // (light i alone; the headlight along the view direction, last); else the scene's own.
  function lightSnippet() {
    if (state.light < 0 && !state.headlight) return [];
    const c = state.camera;
    const lights = state.light < 0 ? [...meta.lights] : [meta.lights[state.light]];
    if (state.headlight) {
      lights.push({ type: "directional", vector: unit(sub(c.target, c.eye)),
        intensity: meta.headlight });
    }
    return lights.flatMap((li) => ["", "[[light]]", `type = "${li.type}"`,
      `${li.type === "directional" ? "direction" : "position"} = ${vec(li.vector)}`,
      `intensity = ${vec(li.intensity)}`]);
  }
  function snippet() {
    const c = state.camera;
    return [
      "[render]", `shading = "${state.shading}"`, `cull_back = ${state.cull}`, "", "[camera]",
      `eye = ${vec(c.eye)}`, `target = ${vec(c.target)}`, `up = ${vec(c.up)}`,
      `fov = ${num(c.fov)}`, `projection = "${c.projection}"`, `near = ${num(c.near)}`,
      `far = ${num(c.far)}`, `height = ${num(c.height)}`,
      ...lightSnippet(),
    ].join("\n");
  }

  // The level of detail while moving: the proxies where the last full frame took longer
  // than the scene's frame budget (render.frame_budget_ms), as the window does; and the
  // moving frame's pixels halved per axis (down to 1/8) while moving frames come further
  // apart than the budget. Moving frames are drawn at the display's pace (one per animation
  // frame, however many events came); the still frame is always the full one.
  let fullMs = 0, settle = null, moveScale = 1, pending = false, lastAt = null;
  const pixel = new Uint8Array(4);
  function finish() { gl.readPixels(0, 0, 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, pixel); }
  // In a compare report's live pair (checking/liveviews.py): a camera the user moved is
  // posted to the report, which sets it in the other view; a camera set so is not posted.
  let userMoved = false;
  window.addEventListener("message", (e) => {
    const d = e.data;
    if (!d || d.viewer !== "set" || e.source !== window.parent) return;
    state.camera = JSON.parse(JSON.stringify(d.camera));
    userMoved = false;
    still();
  });
  function still() {
    const t0 = performance.now();
    draw(false);
    finish();
    fullMs = performance.now() - t0;
    if (userMoved && window.parent !== window) {
      window.parent.postMessage({ viewer: "camera", camera: state.camera }, "*");
    }
    userMoved = false;
    lastAt = null;
    if (moveScale > 1) moveScale /= 2;  // the next move tries the finer pixels again
    document.getElementById("camera").textContent = snippet();
    root.dataset.viewer = "still";
  }
  function movingFrame(now) {
    pending = false;
    const budget = meta.frame_budget_ms;
    if (budget > 0) {
      const shrink = moveScale < 8 && !meta.peel;  // the peel targets are the scene's size
      if (lastAt !== null && now - lastAt > budget && shrink) moveScale *= 2;
      lastAt = now;
      draw(fullMs > budget, moveScale);
    } else draw(false);
  }
  function moved() {
    root.dataset.viewer = "moving";
    userMoved = true;
    clearTimeout(settle);
    settle = setTimeout(still, 150);
    if (!pending) {
      pending = true;
      requestAnimationFrame(movingFrame);
    }
  }
  // For benchmarks/export.py: `frames` animation frames, each orbiting a little -> fps.
  window.viewerPage.orbitFps = (frames) => new Promise((resolve) => {
    let n = 0, t0 = null;
    const step = (now) => {
      if (t0 === null) t0 = now;
      if (n++ < frames) {
        orbit(4, 1);
        moved();
        requestAnimationFrame(step);
      } else resolve({ fps: (frames - 1) * 1000 / (now - t0), scale: moveScale });
    };
    requestAnimationFrame(step);
  });
  window.viewerPage.fullFps = (frames) => {
    const t0 = performance.now();
    for (let i = 0; i < frames; i++) still();
    return frames * 1000 / (performance.now() - t0);
  };

  // Input: the window's bindings (bindings.py's rows the page has, emitted by Python).
  const keys = new Map();
  for (const b of meta.bindings) keys.set(`${b.mods}+${b.key}`, b.command);  // F, 1, Tab
  const label = (b) => (b.mods ? b.mods + "+" : "") + b.key;  // "Shift+Left drag": 15
  const width = Math.max(...meta.bindings.map((b) => label(b).length)) + 2;
  document.getElementById("help").textContent = meta.bindings
    .map((b) => label(b).padEnd(width) + b.doc).join("\n");
  function rotate(v, axis, angle) {  // Rodrigues
    const k = unit(axis), cs = Math.cos(angle), sn = Math.sin(angle);
    return add(add(mul(v, cs), mul(cross(k, v), sn)), mul(k, dot(k, v) * (1 - cs)));
  }
  function command(cmd) {
    const c = state.camera, [what, arg] = cmd.split(" ");
    if (what === "shading") {
      const order = ["flat", "gouraud", "phong"];
      state.shading = arg === "cycle" ? order[(order.indexOf(state.shading) + 1) % 3] : arg;
    } else if (what === "term") {
      const i = meta.terms.indexOf(arg);
      state.terms[i] = !state.terms[i];
    } else if (cmd === "wireframe") {
      state.wire = !state.wire;
    } else if (cmd === "lights cycle") {  // state.py's cycle_light
      const n = meta.n_lights, next = state.light + 1;
      state.light = next >= n || n < 2 ? -1 : next;
    } else if (cmd === "headlight") {
      state.headlight = !state.headlight;
    } else if (cmd === "cull back") {
      state.cull = !state.cull;
    } else if (cmd === "camera projection") {
      if (c.projection === "perspective") {
        c.projection = "orthographic";
        c.height = 2 * Math.sqrt(dot(sub(c.eye, c.target), sub(c.eye, c.target))) *
          Math.tan((c.fov * Math.PI / 180) / 2);
      } else c.projection = "perspective";
    } else if (cmd === "camera reset") {
      state.camera = JSON.parse(JSON.stringify(meta.camera));
    } else return false;
    return true;
  }
  window.addEventListener("keydown", (e) => {
    if (e.ctrlKey || e.metaKey || e.altKey) return;
    // bindings.lookup: a letter typed upper case is Shift+letter (`L` cycles, `Shift+L` is
    // the headlight, not in the page); other keys are the character typed (`+`, `[`).
    const letter = e.key.length === 1 && e.key.toLowerCase() !== e.key.toUpperCase();
    const shift = letter && e.key === e.key.toUpperCase() ? "Shift" : "";
    const cmd = keys.get(`${shift}+${letter ? e.key.toUpperCase() : e.key}`);
    if (cmd && command(cmd)) { e.preventDefault(); moved(); }
  });
  let drag = null;
  // Left drag orbits; right drag and Shift+left drag pan (the window's gestures).
  canvas.addEventListener("pointerdown", (e) => {
    drag = { x: e.clientX, y: e.clientY, pan: e.button === 2 || (e.button === 0 && e.shiftKey) };
    canvas.setPointerCapture(e.pointerId);
  });
  canvas.addEventListener("contextmenu", (e) => e.preventDefault());
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    if (dx === 0 && dy === 0) return;  // a click without a drag changes nothing
    drag = { x: e.clientX, y: e.clientY, pan: drag.pan };
    if (drag.pan) pan(dx, dy); else orbit(dx, dy);
    moved();
  });
  // controller.py's pan: the point under the cursor at the target's depth follows it.
  function pan(dx, dy) {
    const c = state.camera, f = unit(sub(c.target, c.eye));
    const up = unit(sub(c.up, mul(f, dot(c.up, f)))), right = cross(f, up);
    const d = Math.sqrt(dot(sub(c.eye, c.target), sub(c.eye, c.target)));
    const perPx = c.projection === "orthographic" ? c.height / H
      : 2 * d * Math.tan((c.fov * Math.PI / 180) / 2) / H;
    const shift = mul(add(mul(right, -dx), mul(up, dy)), perPx);
    c.eye = add(c.eye, shift);
    c.target = add(c.target, shift);
    refit(c);
  }
  function orbit(dx, dy) {
    const c = state.camera, speed = Math.PI / H;
    let off = sub(c.eye, c.target);
    const right = cross(unit(mul(off, -1)), c.up);
    off = rotate(off, c.up, -dx * speed);
    const up = rotate(c.up, right, -dy * speed);
    off = rotate(off, right, -dy * speed);
    c.eye = add(c.target, off);
    c.up = up;
    refit(c);
  }
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const c = state.camera, s = Math.exp(Math.sign(e.deltaY) * 0.1);
    c.eye = add(c.target, mul(sub(c.eye, c.target), s));
    c.height *= s;
    refit(c);
    moved();
  }, { passive: false });

  try {
    times.script = performance.now();
    meta.programs = JSON.parse(new TextDecoder().decode(await inflate("viewer-programs")));
    buffers[0] = await inflate("viewer-data0");
    const arrive = (blob) => meta.meshes.forEach((m, i) => {
      for (const d of m.levels) if (d.a_pos.blob === blob) meshes[i].levels.push(level(d));
    });
    meta.meshes.forEach((m, i) => { meshes[i].textures = textures(m); });
    arrive(0);  // the proxies of large meshes, small meshes whole
    if (meta.meshes.some((m) => m.levels.length > 1)) {
      draw(true);  // the first picture
      finish();
      times.first = performance.now();
      buffers[1] = await inflate("viewer-data1");
      times.inflated = performance.now();
      arrive(1);
      times.uploaded = performance.now();
    }
    still();
    times.still = performance.now();
    if (times.first === null) times.first = times.still;
  } catch (err) {
    say(`viewer: ${err.message}`);
    root.dataset.viewer = "failed";
    throw err;
  }
})();
