"""The window on a real desktop: Qt's default (xcb) platform under Xvfb, not offscreen.

Every other GUI test runs on Qt's offscreen platform, which needs none of the system
libraries a real X11 desktop does; a fresh machine with a screen failed at the first
start because of that. Here ``posetrace open`` runs as a user runs it: a subprocess
with ``DISPLAY`` set and no ``QT_QPA_PLATFORM``; the test waits for the window, grabs
it with ``xwd``, checks the photo and the 3D view are drawn, opens File > Open photos
with the real key sequence (``xdotool``), and quits with Ctrl+Q (exit 0).

Also here: the start-up check (:mod:`app.platform_check`) that turns Qt's abort into
one message naming the missing libraries (exit 2), shown by shadowing a library with
``LD_LIBRARY_PATH``, and pyrender's EGL under a real ``DISPLAY`` (no GLX surprise).
"""

from __future__ import annotations

import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from app import platform_check

REPO = Path(__file__).resolve().parents[1]
SAMPLE = REPO / "resources" / "photos" / "mannequin_kick.jpg"
TOOLS = ("Xvfb", "xdotool", "xwd")


def _posetrace() -> list[str]:
    """The ``posetrace`` command as installed (the console script beside this Python),
    else the same entry point through ``python -m``."""
    script = Path(sys.executable).with_name("posetrace")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "core.cli.main"]


def _desktop_env(display: str, **extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("QT_QPA_PLATFORM", "PYOPENGL_PLATFORM")}
    env.update(DISPLAY=display, PYTHONPATH=str(REPO), **extra)
    env.pop("WAYLAND_DISPLAY", None)
    return env


# --- the start-up check, without an X server -----------------------------------------


def test_debian_package_names_follow_debians_rule():
    assert platform_check.debian_package("libxcb-cursor.so.0") == "libxcb-cursor0"
    assert platform_check.debian_package("libxcb-icccm.so.4") == "libxcb-icccm4"
    assert platform_check.debian_package("libxcb-render-util.so.0") == "libxcb-render-util0"
    assert platform_check.debian_package("libxkbcommon-x11.so.0") == "libxkbcommon-x11-0"
    assert platform_check.debian_package("libEGL.so.1") == "libegl1"


def test_check_passes_when_a_platform_is_chosen_or_not_linux():
    assert platform_check.check({"QT_QPA_PLATFORM": "offscreen"}) is None
    assert platform_check.check({}, platform="darwin") is None
    assert platform_check.check({}, platform="win32") is None
    assert platform_check.check({"WAYLAND_DISPLAY": "wayland-0"}) is None


def test_no_display_says_so_and_points_at_offscreen_and_the_command_line():
    p = platform_check.check({})
    assert p is not None and p.reason == "no-display"
    assert "QT_QPA_PLATFORM=offscreen" in p.message and "posetrace solve" in p.message


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the xcb check is Linux's")
def test_window_refuses_cleanly_when_an_xcb_library_is_missing(tmp_path):
    """A broken file shadows libxcb-cursor.so.0 (as if the package were missing): the
    command prints one message naming it and the apt line, exit 2, no Qt abort."""
    if platform_check.xcb_plugin() is None:
        pytest.skip("PySide6 has no xcb platform plugin here")
    shadow = tmp_path / "shadow"
    shadow.mkdir()
    (shadow / "libxcb-cursor.so.0").write_text("not a shared library")
    env = _desktop_env(":97", LD_LIBRARY_PATH=str(shadow))
    r = subprocess.run(
        _posetrace() + ["open", str(SAMPLE)], env=env, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2, r.stderr
    assert "libxcb-cursor.so.0" in r.stderr
    assert "sudo apt-get install" in r.stderr and "libxcb-cursor0" in r.stderr
    assert "Traceback" not in r.stderr and "could not be initialized" not in r.stderr


def test_window_refuses_cleanly_without_a_display():
    env = _desktop_env("")
    env.pop("DISPLAY")
    r = subprocess.run(_posetrace(), env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    assert "no display" in r.stderr and "QT_QPA_PLATFORM=offscreen" in r.stderr


# --- under Xvfb ------------------------------------------------------------------------


def read_xwd(data: bytes) -> np.ndarray:
    """An ``xwd`` dump (ZPixmap, TrueColor) as an RGB array."""
    hdr = struct.unpack(">25I", data[:100])
    header_size, _version, fmt, _depth, w, h = hdr[:6]
    byte_order, bpl, ncolors = hdr[7], hdr[12], hdr[19]
    rmask, gmask, bmask = hdr[14:17]
    if fmt != 2:
        raise ValueError(f"xwd: pixmap format {fmt}, expected ZPixmap (2)")
    n = bpl // w
    raw = np.frombuffer(data, np.uint8, count=bpl * h, offset=header_size + 12 * ncolors)
    px = raw.reshape(h, bpl)[:, : w * n].reshape(h, w, n).astype(np.uint32)
    shifts = range(n) if byte_order == 0 else range(n - 1, -1, -1)
    value = sum(px[:, :, i] << (8 * s) for i, s in enumerate(shifts))

    def channel(mask: int) -> np.ndarray:
        shift = (mask & -mask).bit_length() - 1
        return ((value & mask) >> shift).astype(np.uint8)

    return np.dstack([channel(rmask), channel(gmask), channel(bmask)])


def _free_display() -> str:
    for n in range(90, 140):
        if not Path(f"/tmp/.X11-unix/X{n}").exists() and not Path(f"/tmp/.X{n}-lock").exists():
            return f":{n}"
    pytest.skip("no free X display number")


class Desktop:
    """An Xvfb server and the xdotool/xwd calls the test makes on it."""

    def __init__(self, display: str):
        self.display = display
        self.env = {**os.environ, "DISPLAY": display}

    def run(self, *args: str, timeout: float = 20) -> str:
        r = subprocess.run(args, env=self.env, capture_output=True, text=True, timeout=timeout)
        return r.stdout

    def windows(self, name: str) -> list[tuple[int, str, int, int]]:
        """Visible windows whose title contains ``name``: (id, title, width, height)."""
        out = []
        for wid in self.run("xdotool", "search", "--onlyvisible", "--name", name).split():
            title = self.run("xdotool", "getwindowname", wid).strip()
            geo = self.run("xdotool", "getwindowgeometry", "--shell", wid)
            kv = dict(line.split("=", 1) for line in geo.split() if "=" in line)
            out.append((int(wid), title, int(kv.get("WIDTH", 0)), int(kv.get("HEIGHT", 0))))
        return out

    def wait_window(self, name: str, timeout: float, min_size: int = 200):
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout:
            big = [w for w in self.windows(name) if w[2] >= min_size and w[3] >= min_size]
            if big:
                return max(big, key=lambda w: w[2] * w[3])
            time.sleep(0.3)
        return None

    def grab(self, wid: int) -> np.ndarray:
        # the window itself: Qt may pick a 32-bit visual, whose pixels a grab of the
        # 24-bit root window leaves undefined (black on Xvfb)
        r = subprocess.run(
            ["xwd", "-silent", "-id", str(wid)], env=self.env, capture_output=True, timeout=30
        )
        return read_xwd(r.stdout)

    def keys(self, wid: int, *keys: str) -> None:
        self.run("xdotool", "windowfocus", "--sync", str(wid))
        self.run("xdotool", "key", "--clearmodifiers", *keys)


@pytest.fixture
def desktop():
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        pytest.skip(f"{', '.join(missing)} not installed (.ci/run installs them with apt-get)")
    problem = platform_check.missing_xcb_libraries()
    if problem:
        pytest.skip(f"Qt's xcb plugin lacks {', '.join(problem)} (.ci/run installs them)")
    display = _free_display()
    server = subprocess.Popen(
        ["Xvfb", display, "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    d = Desktop(display)
    t0 = time.monotonic()
    while platform_check.x_server_answers(display) is not True:
        if server.poll() is not None or time.monotonic() - t0 > 20:
            server.kill()
            pytest.skip(f"Xvfb did not start on {display}: {server.stderr.read().decode()[-200:]}")
        time.sleep(0.1)
    yield d
    server.send_signal(signal.SIGTERM)
    try:
        server.wait(10)
    except subprocess.TimeoutExpired:
        server.kill()


def _locate(photo: np.ndarray, screen: np.ndarray) -> tuple[float, tuple[int, int, int, int]]:
    """Where the photo is drawn in the window (any scale): best correlation and box."""
    import cv2

    g = cv2.cvtColor(screen, cv2.COLOR_RGB2GRAY)
    p = cv2.cvtColor(photo, cv2.COLOR_RGB2GRAY)
    best = (-1.0, (0, 0, 0, 0))
    for s in np.linspace(0.15, 1.0, 35):
        tw, th = int(p.shape[1] * s), int(p.shape[0] * s)
        if tw < 40 or th < 40 or tw > g.shape[1] or th > g.shape[0]:
            continue
        t = cv2.resize(p, (tw, th), interpolation=cv2.INTER_AREA)
        res = cv2.matchTemplate(g, t, cv2.TM_CCOEFF_NORMED)
        _, v, _, loc = cv2.minMaxLoc(res)
        if v > best[0]:
            best = (float(v), (loc[0], loc[1], tw, th))
    return best


def test_window_opens_draws_and_quits_on_a_real_x_server(desktop, tmp_path, capsys):
    import cv2

    log = []
    t0 = time.monotonic()
    app = subprocess.Popen(
        _posetrace() + ["open", str(SAMPLE)],
        env=_desktop_env(desktop.display, PYTHONFAULTHANDLER="1"),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        win = desktop.wait_window("posetrace", timeout=120)
        if win is None:
            app.kill()
            _, err = app.communicate(timeout=30)
            pytest.fail(f"no posetrace window appeared within 120 s; stderr:\n{err[-2000:]}")
        wid, title, w, h = win
        log.append(f"window {title!r} {w}x{h} after {time.monotonic() - t0:.1f} s")
        # the first paint (photo, overlay, first 3D frame) may take a few seconds on a
        # loaded machine: grab until the window is no longer blank
        t1 = time.monotonic()
        screen = desktop.grab(wid)
        while screen.std() < 5 and time.monotonic() - t1 < 60:
            time.sleep(1.0)
            screen = desktop.grab(wid)
        time.sleep(2.0)
        screen = desktop.grab(wid)
        log.append(f"first paint after {time.monotonic() - t0:.1f} s")
        cv2.imwrite(str(tmp_path / "xvfb_window.png"), screen[:, :, ::-1])
        if os.environ.get("POSETRACE_SCREENSHOT_DIR"):
            out = Path(os.environ["POSETRACE_SCREENSHOT_DIR"]) / "xvfb_window.png"
            cv2.imwrite(str(out), screen[:, :, ::-1])

        # the photo is drawn (found in the grab by correlation, at whatever scale)
        photo = cv2.imread(str(SAMPLE))[:, :, ::-1]
        score, (x, y, pw, ph) = _locate(photo, screen)
        region = screen[y : y + ph, x : x + pw].astype(float)
        log.append(
            f"photo drawn at {x},{y} {pw}x{ph}, correlation {score:.2f}, std {region.std():.1f}"
        )
        assert score > 0.6, (
            f"the sample photo is not visible in the window (correlation {score:.2f})"
        )
        assert region.std() > 20

        # the 3D view is drawn: the figure's left (red) and right (blue) sides, outside
        # the photo, on a view that is neither blank nor black
        rest = screen.astype(int).copy()
        rest[y : y + ph, x : x + pw] = 128
        r, g, b = rest[..., 0], rest[..., 1], rest[..., 2]
        red = int(((r > 150) & (g < 120) & (b < 110)).sum())
        blue = int(((b > 140) & (r < 110) & (g < 150)).sum())
        log.append(f"3D view: {red} red and {blue} blue figure pixels outside the photo")
        assert red > 300 and blue > 300, "the 3D view shows no figure (EGL under DISPLAY?)"
        assert screen.mean() > 20, "black window"

        # File > Open photos through the real key sequence: its dialog appears
        desktop.keys(wid, "ctrl+o")
        dialog = desktop.wait_window("Open photos", timeout=30, min_size=100)
        log.append(f"Ctrl+O: dialog {dialog[1] if dialog else None!r}")
        assert dialog is not None, "Ctrl+O opened no 'Open photos' dialog"
        desktop.keys(dialog[0], "Escape")
        t1 = time.monotonic()
        while desktop.windows("Open photos") and time.monotonic() - t1 < 20:
            time.sleep(0.2)
        assert not desktop.windows("Open photos"), "Escape did not close the dialog"

        # quit cleanly: Ctrl+Q. The photo opened from the command line is an unsaved
        # session, so Quit asks Save / Discard / Cancel: Tab from the default (Save) to
        # Discard, Space presses it
        desktop.keys(wid, "ctrl+q")
        ask = desktop.wait_window("Unsaved changes", timeout=30, min_size=50)
        log.append(f"Ctrl+Q: asks {ask[1] if ask else None!r}")
        assert ask is not None, "Ctrl+Q neither quit nor asked about the unsaved session"
        shot = desktop.grab(ask[0])
        cv2.imwrite(str(tmp_path / "xvfb_unsaved.png"), shot[:, :, ::-1])
        desktop.keys(ask[0], "Tab", "space")
        rc = app.wait(timeout=60)
        out, err = app.communicate(timeout=30)
        log.append(f"Discard: exit {rc} after {time.monotonic() - t0:.1f} s in all")
        assert rc == 0, err[-2000:]
        assert "Traceback" not in err, err[-2000:]
    finally:
        if app.poll() is None:
            app.kill()
            app.wait(10)
        with capsys.disabled():
            for line in log:
                print(f"\n[xvfb] {line}", end="")
            print()


def test_pyrender_egl_works_with_a_display_set(desktop, capsys):
    """The 3D view's renderer under a real DISPLAY: EGL is chosen (not GLX), a frame
    renders and is not blank; its time is reported."""
    code = (
        "import os, time, json\n"
        "from app.render.render3d import SkeletonRenderer\n"
        "from core.geometry.camera import OrbitCamera\n"
        "from core.body.skeleton import default_character\n"
        "ch = default_character()\n"
        "r = SkeletonRenderer(ch, 640, 480)\n"
        "x = ch.neutral_pose()\n"
        "cam = OrbitCamera(target=(float(x[0]), float(x[1]), float(x[2])))\n"
        "img = r.render(x, cam)\n"
        "t = []\n"
        "for _ in range(5):\n"
        "    t0 = time.perf_counter(); img = r.render(x, cam); t.append(time.perf_counter() - t0)\n"
        "import numpy as np\n"
        "print(json.dumps({'platform': os.environ.get('PYOPENGL_PLATFORM'), "
        "'std': float(np.asarray(img).std()), 'ms': 1e3 * sorted(t)[2], "
        "'shape': list(np.asarray(img).shape)}))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        env=_desktop_env(desktop.display),
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    import json

    info = json.loads(r.stdout.strip().splitlines()[-1])
    with capsys.disabled():
        print(f"\n[xvfb] pyrender with DISPLAY set: {info}")
    assert info["platform"] == "egl"
    assert info["std"] > 5


def test_readme_and_ci_install_the_same_system_packages():
    """The README's apt line is the one the check knows, and .ci/run installs it all."""
    readme = (REPO / "README.md").read_text()
    assert f"sudo apt-get install {platform_check.README_APT_PACKAGES}" in readme
    ci = (REPO / ".ci" / "run").read_text()
    for pkg in platform_check.README_APT_PACKAGES.split():
        assert pkg in ci, f".ci/run does not install {pkg}"
