// The 3D view of a recon report: the run's mesh (binary glTF embedded in the page as base64, +Y up,
// metres) with its vertex colours, a hemisphere light and a headlight, orbit controls. Inlined into
// report.html by pipeline/report/viewer_assets.cc; 'three' and its addons resolve through the page's
// import map (data: URLs), so the page works offline and from file://.
// The container's data-status tells tests how it went: loading, ready, no-webgl, empty or error.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';

const container = document.getElementById('viewer');
const message = document.getElementById('viewer-message');
const info = document.getElementById('viewer-info');

function setStatus(status, text) {
  container.dataset.status = status;
  message.textContent = text || '';
  message.hidden = !text;
}

function decodeBase64(text) {
  const binary = atob(text.replace(/\s+/g, ''));
  const bytes = new Uint8Array(binary.length);
  for (let i = 0; i < binary.length; ++i) bytes[i] = binary.charCodeAt(i);
  return bytes.buffer;
}

// Vertex and triangle counts, and an unlit copy of each material (the colours exactly as captured).
function inspect(root) {
  let vertices = 0;
  let triangles = 0;
  const materials = [];
  root.traverse((object) => {
    if (!object.isMesh && !object.isPoints) return;
    const geometry = object.geometry;
    const count = geometry.attributes.position ? geometry.attributes.position.count : 0;
    vertices += count;
    if (object.isMesh) triangles += (geometry.index ? geometry.index.count : count) / 3;
    if (!object.isMesh) return;
    const coloured = geometry.attributes.color !== undefined;
    const unlit = new THREE.MeshBasicMaterial({
      vertexColors: coloured,
      color: coloured ? 0xffffff : 0x9a9a9a,
      side: object.material.side,
    });
    materials.push({ object, lit: object.material, unlit });
  });
  return { vertices, triangles, materials };
}

function show(gltf, renderer) {
  const root = gltf.scene;
  const box = new THREE.Box3().setFromObject(root);
  if (box.isEmpty()) {
    setStatus('empty', 'The mesh file holds no geometry.');
    return;
  }
  const { vertices, triangles, materials } = inspect(root);
  const size = box.getSize(new THREE.Vector3());
  const centre = box.getCenter(new THREE.Vector3());
  const radius = Math.max(size.length() / 2, 1e-3);

  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf3f4f6);
  scene.add(root);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x8a8a8a, 1.4));
  const camera = new THREE.PerspectiveCamera(50, 1, radius / 200, radius * 50);
  const headlight = new THREE.DirectionalLight(0xffffff, 1.4);
  headlight.position.set(0.4, 0.6, 0);
  headlight.target.position.set(0, 0, -1);
  camera.add(headlight, headlight.target);
  scene.add(camera);
  const gridSize = Math.max(size.x, size.z) * 1.4;
  const grid = new THREE.GridHelper(gridSize, 14, 0xb0b4ba, 0xd6d9dd);
  grid.position.set(centre.x, box.min.y, centre.z);
  scene.add(grid);

  const controls = new OrbitControls(camera, renderer.domElement);
  const render = () => renderer.render(scene, camera);
  controls.addEventListener('change', render);
  const home = () => {
    controls.target.copy(centre);
    const direction = new THREE.Vector3(0.55, 0.45, 1).normalize();
    camera.position.copy(centre).addScaledVector(direction, radius * 2.3);
    camera.lookAt(centre);
    controls.update();
    render();
  };
  const resize = () => {
    const width = Math.max(container.clientWidth, 200);
    const height = Math.round(Math.min(640, width * 0.6));
    renderer.setSize(width, height);
    camera.aspect = width / height;
    camera.updateProjectionMatrix();
    render();
  };
  document.getElementById('viewer-unlit').addEventListener('change', (event) => {
    for (const m of materials) m.object.material = event.target.checked ? m.unlit : m.lit;
    render();
  });
  document.getElementById('viewer-reset').addEventListener('click', home);
  window.addEventListener('resize', resize);
  resize();
  home();
  info.textContent = `${vertices.toLocaleString('en')} vertices, ${Math.round(triangles).toLocaleString('en')} ` +
    `triangles, ${size.x.toFixed(2)} × ${size.y.toFixed(2)} × ${size.z.toFixed(2)} m.`;
  container.dataset.vertices = String(vertices);
  setStatus('ready', '');
}

function start() {
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (error) {
    setStatus('no-webgl', `This browser cannot show the 3D view (WebGL unavailable: ${error.message}).`);
    return;
  }
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  container.insertBefore(renderer.domElement, message);
  const buffer = decodeBase64(document.getElementById('mesh-glb').textContent);
  new GLTFLoader().parse(buffer, '', (gltf) => show(gltf, renderer), (error) => {
    console.error('recon report: cannot load the mesh:', error);
    setStatus('error', `The mesh could not be loaded: ${error.message || error}`);
  });
}

start();
