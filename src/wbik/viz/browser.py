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
