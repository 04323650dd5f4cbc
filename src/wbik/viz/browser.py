"""Screenshots of Meshcat pages in headless Chromium, driven by Selenium (optional extras).

Needs the Debian packages ``chromium`` and ``chromium-driver`` and the Python package
``selenium``; nothing is downloaded (the browser and driver paths are given explicitly).
WebGL renders in software through SwiftShader.
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"

CHROMIUM_FLAGS = [
    "--headless", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-dev-shm-usage", "--hide-scrollbars", "--mute-audio",
]

# Counts the meshes under a Meshcat path that are visible (themselves and all ancestors).
_COUNT_MESHES = """
const path = arguments[0];
if (typeof viewer === 'undefined' || !viewer.scene_tree) return -1;
let node = viewer.scene_tree;
for (const name of path) {
    node = node.children[name];
    if (node === undefined) return 0;
}
let visible = true;
for (let o = node.object; o; o = o.parent) visible = visible && o.visible;
if (!visible) return 0;
let n = 0;
node.object.traverseVisible(o => { if (o.isMesh) n += 1; });
return n;
"""


# For each Meshcat path given: whether its object was built, whether it and its ancestors are
# visible, its meshes' triangles, how many of them one render of the scene draws (every draw
# call three.js makes for it, frustum culling off), the lowest opacity of the materials drawn,
# and its box in the axes of /meshcat (wbik's world frame: the robot's placements are sent in
# it). Paths that do not exist are not created.
_OBJECT_REPORT = """
const paths = arguments[0];
const THREE = MeshCat.THREE;
function find(path) {
    let node = viewer.scene_tree;
    for (const name of path) {
        node = node && node.children[name];
    }
    return node;
}
const world = find(['meshcat']);
viewer.scene.updateMatrixWorld(true);
const toWorld = new THREE.Matrix4().copy(world.object.matrixWorld).invert();
const M = new THREE.Matrix4();
const report = [];
const hooked = [];
for (const path of paths) {
    const node = find(path.concat(['<object>']));
    const entry = {built: false};
    report.push(entry);
    if (!node) continue;
    let visible = true;
    for (let o = node.object; o; o = o.parent) visible = visible && o.visible;
    Object.assign(entry, {built: true, visible: visible, meshes: 0, triangles: 0, drawn: 0,
                          opacity: 1, lo: [Infinity, Infinity, Infinity],
                          hi: [-Infinity, -Infinity, -Infinity]});
    node.object.traverse(m => {
        if (!m.isMesh || !m.geometry || !m.geometry.attributes.position) return;
        const g = m.geometry, pos = g.attributes.position;
        entry.meshes += 1;
        entry.triangles += (g.index ? g.index.count : pos.count) / 3;
        const e = M.multiplyMatrices(toWorld, m.matrixWorld).elements;
        const a = pos.array, stride = pos.isInterleavedBufferAttribute ? pos.data.stride : 3;
        const off = pos.isInterleavedBufferAttribute ? pos.offset : 0;
        let x0 = entry.lo[0], y0 = entry.lo[1], z0 = entry.lo[2];
        let x1 = entry.hi[0], y1 = entry.hi[1], z1 = entry.hi[2];
        for (let i = 0; i < pos.count; i++) {
            const k = i * stride + off, x = a[k], y = a[k + 1], z = a[k + 2];
            const wx = e[0] * x + e[4] * y + e[8] * z + e[12];
            const wy = e[1] * x + e[5] * y + e[9] * z + e[13];
            const wz = e[2] * x + e[6] * y + e[10] * z + e[14];
            if (wx < x0) x0 = wx;
            if (wx > x1) x1 = wx;
            if (wy < y0) y0 = wy;
            if (wy > y1) y1 = wy;
            if (wz < z0) z0 = wz;
            if (wz > z1) z1 = wz;
        }
        entry.lo = [x0, y0, z0];
        entry.hi = [x1, y1, z1];
        hooked.push([m, m.frustumCulled, m.onAfterRender]);
        m.frustumCulled = false;
        m.onAfterRender = (renderer, scene, camera, geometry, material, group) => {
            const n = group ? group.count : (geometry.index ? geometry.index.count
                                                            : geometry.attributes.position.count);
            entry.drawn += Math.min(n, (geometry.index ? geometry.index.count
                                        : geometry.attributes.position.count)) / 3;
            entry.opacity = Math.min(entry.opacity, material.opacity);
        };
    });
    if (!entry.meshes) {
        entry.lo = null;
        entry.hi = null;
    }
}
try {
    viewer.renderer.render(viewer.scene, viewer.camera);
} finally {
    for (const [m, culled, hook] of hooked) {
        m.frustumCulled = culled;
        m.onAfterRender = hook;
    }
}
return report;
"""


def missing() -> str | None:
    """Why browser screenshots cannot be taken here, or None when they can."""
    for path in (CHROMIUM, CHROMEDRIVER):
        if not Path(path).exists():
            return f"{path} is not installed (Debian packages chromium, chromium-driver)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "the Python package selenium is not installed"
    return None


def chromium_screenshot(url_or_path, out, size=(800, 600), budget_ms: int = 8000,
                        profile_dir: str | Path | None = None, timeout: float = 120.0) -> Path:
    """One screenshot with the Chromium command line (no Selenium): the page is given
    ``budget_ms`` of virtual time to load its meshes first. A recorded replay starts playing
    when loaded, so the picture shows it some way in; use ``Browser.seek`` for a given time."""
    import subprocess

    out = Path(out).resolve()
    url = str(url_or_path)
    if "://" not in url:
        url = Path(url).resolve().as_uri()
    profile = Path(profile_dir or tempfile.mkdtemp(prefix="wbik-chromium-"))
    try:
        subprocess.run([CHROMIUM, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                        f"--window-size={size[0]},{size[1]}",
                        f"--virtual-time-budget={int(budget_ms)}", f"--screenshot={out}", url],
                       check=True, timeout=timeout, stdin=subprocess.DEVNULL,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    finally:
        if profile_dir is None:
            shutil.rmtree(profile, ignore_errors=True)
    if not out.exists():
        raise RuntimeError(f"chromium wrote no screenshot to {out}")
    return out


class Browser:
    """One headless Chromium window of ``size`` pixels with a fresh profile.

    Use as a context manager (the browser is always quit and its profile removed)."""

    def __init__(self, size=(800, 600), profile_dir: str | Path | None = None,
                 page_load_timeout: float = 60.0):
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service

        reason = missing()
        if reason:
            raise RuntimeError(reason)
        self._own_profile = profile_dir is None
        self.profile = Path(profile_dir or tempfile.mkdtemp(prefix="wbik-chromium-"))
        self.profile.mkdir(parents=True, exist_ok=True)
        options = webdriver.ChromeOptions()
        options.binary_location = CHROMIUM
        for flag in CHROMIUM_FLAGS:
            options.add_argument(flag)
        options.add_argument(f"--user-data-dir={self.profile}")
        options.add_argument(f"--window-size={size[0]},{size[1]}")
        self.size = tuple(size)
        self.driver = webdriver.Chrome(options=options, service=Service(CHROMEDRIVER))
        try:
            self.driver.set_page_load_timeout(page_load_timeout)
            self.driver.set_script_timeout(30)
            # --window-size sets the outer window in some versions: size the viewport exactly
            self.driver.execute_cdp_cmd("Emulation.setDeviceMetricsOverride", {
                "width": size[0], "height": size[1], "deviceScaleFactor": 1, "mobile": False})
        except BaseException:
            self.quit()
            raise

    def open(self, url_or_path) -> None:
        url = str(url_or_path)
        if "://" not in url:
            url = Path(url).resolve().as_uri()
        self.driver.get(url)

    def run(self, script: str, *args):
        return self.driver.execute_script(script, *args)

    def mesh_count(self, path=("meshcat", "pinocchio", "visuals")) -> int:
        """Visible meshes under a Meshcat path (-1 while the viewer is not up yet)."""
        return int(self.run(_COUNT_MESHES, list(path)))

    def wait_meshes(self, expected: int, path=("meshcat", "pinocchio", "visuals"),
                    timeout: float = 60.0, settle: float = 0.3) -> int:
        """Wait until at least ``expected`` meshes are visible under ``path``; the count."""
        deadline = time.monotonic() + timeout
        n = -1
        while time.monotonic() < deadline:
            n = self.mesh_count(path)
            if n >= expected:
                time.sleep(settle)  # let the next animation frame draw them
                return n
            time.sleep(0.1)
        raise TimeoutError(f"{n} of {expected} meshes under {'/'.join(path)} after "
                           f"{timeout:g} s")

    def wait_animation(self, timeout: float = 30.0) -> float:
        """Wait until a recorded animation is loaded; its duration (s)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            d = self.run("return (typeof viewer !== 'undefined' && viewer.animator && "
                         "viewer.animator.actions.length) ? viewer.animator.duration : 0;")
            if d:
                return float(d)
            time.sleep(0.1)
        raise TimeoutError(f"no animation loaded after {timeout:g} s")

    def seek(self, t: float) -> None:
        """Pause the animation and show time t (s)."""
        self.run("viewer.animator.pause(); viewer.animator.seek(arguments[0]); "
                 "viewer.render();", float(t))

    def object_report(self, paths) -> list[dict]:
        """What the page made of the objects at these Meshcat paths (lists of names, e.g.
        ``["meshcat", "pinocchio", "visuals", "base_link_0"]``), one dict each: ``built``
        (False: nothing there), ``visible`` (it and every ancestor), ``meshes``,
        ``triangles``, ``drawn`` (the triangles one render of the scene draws for it, with
        frustum culling off: fewer than ``triangles`` when a sub-mesh has no drawable
        material), ``opacity`` (lowest over the materials drawn) and ``lo``/``hi``, its
        box in the axes of /meshcat (wbik's world frame)."""
        return self.run(_OBJECT_REPORT, [list(p) for p in paths])

    def set_visible(self, path, visible: bool) -> None:
        self.run("const n = viewer.scene_tree.find(arguments[0]); n.object.visible = arguments[1];"
                 " viewer.render();", list(path), bool(visible))

    def render(self) -> None:
        self.run("viewer.render();")

    def screenshot(self, path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.render()
        if not self.driver.save_screenshot(str(path)):
            raise RuntimeError(f"could not write the screenshot {path}")
        return path

    def quit(self) -> None:
        driver = getattr(self, "driver", None)
        if driver is not None:
            try:
                driver.quit()
            finally:
                self.driver = None
        if self._own_profile:
            shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> Browser:
        return self

    def __exit__(self, *exc) -> None:
        self.quit()
